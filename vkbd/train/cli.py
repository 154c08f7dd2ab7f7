"""`vkbd train`: parse options into a TrainConfig and run it (vkbd.train.sac); `--condition all` trains both
shipped conditions at once, one process and one core each.

The defaults the help states and the checks on the values are TrainConfig's own (vkbd.train.config); this
module checks only what TrainConfig cannot know: an option's syntax, the options' combinations, the files.
TrainConfig is imported only when the command runs or shows its help: it loads the physics, and every
`vkbd` command line builds this one.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer
from pydantic import ValidationError
from typer.core import TyperCommand

from vkbd.errors import VkbdError
from vkbd.train.state import RunState

if TYPE_CHECKING:
    from vkbd.train.config import TrainConfig

ALL = "all"
STAGES = {"1": [1], "2": [2], "all": [1, 2]}
# The options named otherwise than the TrainConfig field they set (the rest: `--field-name`).
FLAGS = {"stages": "--stage", "arm": "--motor", "noise.signal_sd": "--noise-signal",
         "noise.constant_sd": "--noise-constant", "noise.interval_s": "--noise-interval",
         "ent_coef_init": "--ent-coef", "critic_warmup_steps": "--critic-warmup", "torch_threads": "--threads",
         "checkpoint_every_s": "--checkpoint-every", "snapshot_eval_phrases": "--snapshot-eval",
         "stop_at_perfect_snapshot": "--train-past-perfect"}
_BOUND_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


def flag(loc: tuple) -> str:
    """The option that sets the TrainConfig field at `loc` (a pydantic error location)."""
    for n in range(len(loc), 0, -1):
        name = ".".join(map(str, loc[:n]))
        if name in FLAGS:
            return FLAGS[name]
    return "--" + str(loc[0]).replace("_", "-")


def defaults() -> TrainConfig:
    from vkbd.train.config import TrainConfig

    return TrainConfig()


# ---- TrainConfig's checks, reported as the options the user typed -----------------------------

def _bounds(field: str) -> dict:
    """The bounds TrainConfig sets on `field`: {"gt": 0, "lt": 1} for (0, 1)."""
    from vkbd.train.config import TrainConfig

    return {k: getattr(m, k) for m in TrainConfig.model_fields[field].metadata
            for k in ("gt", "ge", "lt", "le") if hasattr(m, k)}


def _interval(b: dict) -> str:
    low, high = b.get("gt", b.get("ge")), b.get("lt", b.get("le"))
    return f"{'(' if 'gt' in b else '['}{low:g}, {high:g}{')' if 'lt' in b else ']'}"


def _requirement(b: dict) -> str:
    """Bounds in words: 'must be positive', 'must lie in (0, 1)'."""
    low, high = b.get("gt", b.get("ge")), b.get("lt", b.get("le"))
    if low is not None and high is not None:
        return f"must lie in {_interval(b)}"
    if low == 0:
        return "must be positive" if "gt" in b else "must be non-negative"
    if low is not None:
        return f"must be {'above' if 'gt' in b else 'at least'} {low:g}"
    return f"must be {'below' if 'lt' in b else 'at most'} {high:g}"


def _problem(err: dict) -> str:
    """One pydantic error on TrainConfig as the user reads it: the option, what it needs, what it got."""
    loc = tuple(err["loc"])
    if err["type"] in _BOUND_ERRORS:  # a field's own bounds, both sides; within a field, the one it broke
        bounds = (_bounds(loc[0]) if len(loc) == 1 else {}) or err["ctx"]
        return f"{flag(loc)} {_requirement(bounds)}, got {err['input']}"
    msg = err["msg"].removeprefix("Value error, ")
    return f"{flag(loc)}: {msg[:1].lower()}{msg[1:]}, got {err['input']!r}"


def config_from_options(fields: dict) -> TrainConfig:
    """TrainConfig with its own checks, each failure one line naming the option."""
    from vkbd.train.config import TrainConfig

    try:
        return TrainConfig(**fields)
    except ValidationError as exc:
        raise VkbdError("\n".join(dict.fromkeys(_problem(e) for e in exc.errors()))) from None


# ---- the help: TrainConfig's defaults, filled in when it is shown -----------------------------

def _shown(value) -> str:
    """A default as the help writes it: 256,256; 0.99; 3e-4."""
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    if isinstance(value, float) and 0 < abs(value) < 1e-3:
        mantissa, exponent = f"{value:e}".split("e")
        return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _count(n: int) -> str:
    return f"{n / 1e6:g}M" if n >= 1_000_000 else f"{n / 1e3:g}k" if n >= 1000 else str(n)


def help_values() -> dict[str, str]:
    """What the {placeholders} of the options' help stand for: TrainConfig's defaults, its bounds on gamma."""
    d = defaults()
    return {**{name: _shown(value) for name, value in d}, "actuator": d.arm.motor.actuator,
            "steps_1": _count(d.steps[1]), "steps_2": _count(d.steps[2]), "gradient_steps_1": str(d.gradient_steps[1]), "gamma_bounds": _interval(_bounds("gamma"))}


class TrainCommand(TyperCommand):
    """`vkbd train`: the {placeholders} in its options' help become TrainConfig's values as the help is shown."""

    def format_help(self, ctx, formatter) -> None:
        values = help_values()
        for param in self.params:
            if getattr(param, "help", None):
                param.help = param.help.format_map(values)
        super().format_help(ctx, formatter)


def merge_resume(saved: dict, overrides: dict) -> dict:
    """The config a resumed run continues with: its own, with only `--steps` allowed to change it.

    Any other flag given with --resume that contradicts the run's config is an error; one that repeats
    it is fine.
    """
    merged = dict(saved)
    for key, value in overrides.items():
        if value is None:
            continue
        if key == "steps":
            merged["steps"] = {str(k): v for k, v in value.items()}
            continue
        if saved.get(key) != value:
            raise VkbdError(f"--resume: {flag((key,))} {value!r} contradicts the run's own setting {saved.get(key)!r} "
                            f"(config.json); resume without it, or train a new run in another --out")
    return merged


def _int_list(text: str, lengths: tuple[int, ...], error: str) -> list[int]:
    """'128,128' -> [128, 128]; VkbdError(error) unless it is that many integers."""
    try:
        values = [int(part) for part in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in lengths:
        raise VkbdError(error)
    return values


def _per_stage(text: str | None, option: str, what: str) -> dict[int, int] | None:
    """'24000' -> both stages 24000; '400000,700000' -> stage 1 400k, stage 2 700k (--steps, --gradient-steps)."""
    if text is None:
        return None
    counts = _int_list(text, (1, 2), f"{option}: expected N or N1,N2 ({what} of stage 1 and stage 2), got {text!r}")
    return {1: counts[0], 2: counts[-1]}


def _stage_list(text: str | None, option: str) -> list[int] | None:
    """--reset-spread-stages 1,2 -> [1, 2] (which stages exist is TrainConfig's check)."""
    if text is None:
        return None
    try:
        return sorted({int(part) for part in text.split(",")})
    except ValueError:
        raise VkbdError(f"{option}: expected 1, 2 or 1,2, got {text!r}") from None


def train_command(
    condition: Optional[str] = typer.Option(None, "--condition", help="mid-air | surface | all (both, in parallel, one core each); default {condition}"),
    stage: str = typer.Option("all", "--stage", help="1 | 2 | all"),
    steps: Optional[str] = typer.Option(None, "--steps", help="env steps per stage: N for each, or N1,N2 (default: {steps_1} stage 1, which stops at convergence, {steps_2} stage 2)"),
    layout: Optional[Path] = typer.Option(None, "--layout", help="layout JSON (default: the study keyboard)"),
    corpus: Optional[Path] = typer.Option(None, "--corpus", help="stage-2 text (default: built-in corpus)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out as it was configured"),
    out: Optional[Path] = typer.Option(None, "--out", help="run directory (default: runs/<condition>; with --condition all: OUT/<condition>)"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    motor: Optional[str] = typer.Option(None, "--motor", help="second-order (muscle-like activation) | instant (the paper's torque motors); default {actuator}"),
    n_envs: Optional[int] = typer.Option(None, "--n-envs", help="arms stepped together in one process (default {n_envs})"),
    gradient_steps: Optional[str] = typer.Option(None, "--gradient-steps", help="learner updates per vector step of n-envs env steps: N for each stage, or N1,N2 (default {gradient_steps_1})"),
    init_from: Optional[Path] = typer.Option(None, "--init-from", help="--stage 2: start from the checkpoint of a run that trained stage 1"),
    checkpoint_every: Optional[float] = typer.Option(None, "--checkpoint-every", help="seconds between checkpoints (default {checkpoint_every_s})"),
    threads: Optional[int] = typer.Option(None, "--threads", help="torch threads (default {torch_threads})"),
    learning_rate: Optional[float] = typer.Option(None, "--learning-rate", help="Adam learning rate (default {learning_rate})"),
    gamma: Optional[float] = typer.Option(None, "--gamma", help="discount factor in {gamma_bounds} (default {gamma})"),
    noise_signal: Optional[float] = typer.Option(None, "--noise-signal", help="sd of the signal-dependent motor noise (default: the motor model's)"),
    noise_constant: Optional[float] = typer.Option(None, "--noise-constant", help="sd of the constant motor noise (default: the motor model's)"),
    noise_interval: Optional[float] = typer.Option(None, "--noise-interval", help="seconds each motor-noise draw is held (default: the motor model's)"),
    reset_spread: Optional[float] = typer.Option(None, "--reset-spread", help="share of phrases starting from a random posture and motor state (default {reset_spread})"),
    reset_spread_stages: Optional[str] = typer.Option(None, "--reset-spread-stages", help="the stages whose phrases may start spread: 1, 2 or 1,2 (default {reset_spread_stages})"),
    episode_end: Optional[str] = typer.Option(None, "--episode-end", help="stage 2: what ends an episode: press (the paper), release (the fingertip armed again after a press) or phrase (a press within a phrase is not terminal); default {episode_end}"),
    start_motor: Optional[str] = typer.Option(None, "--start-motor", help="motors at a phrase start: rest (the arm starts falling) or hold (holding the start posture against gravity); default {start_motor}"),
    start_motor_stages: Optional[str] = typer.Option(None, "--start-motor-stages", help="the stages whose phrases start with --start-motor: 1, 2 or 1,2; the others start at rest (default {start_motor_stages})"),
    sensory_delay: Optional[str] = typer.Option(None, "--sensory-delay", help="seconds until the policy senses its arm, PROPRIOCEPTION,VISION: joint state, fingertip (default {sensory_delay_s}: at once)"),
    efference_copies: Optional[int] = typer.Option(None, "--efference-copies", help="the policy also sees its commands of the last N control steps (with --sensory-delay: as many as the longest delay's steps; default {efference_steps}: none)"),
    target_size: Optional[str] = typer.Option(None, "--target-size", help="the target size the policy is shown: drawn (the key as drawn) or zone (what the keyboard accepts: on a keyboard whose press rule gives each key its cell, the cell); default {target_size}"),
    passage_chars: Optional[str] = typer.Option(None, "--passage-chars", help="stage-2 passage lengths in characters, MIN,MAX (default {passage_chars}: the paper's)"),
    hidden: Optional[str] = typer.Option(None, "--hidden", help="hidden layer widths of actor and critics, e.g. 128,128 (default {hidden})"),
    critic_hidden: Optional[str] = typer.Option(None, "--critic-hidden", help="hidden layer widths of the critics alone (default: as --hidden)"),
    algorithm: Optional[str] = typer.Option(None, "--algorithm", help="the learner: sac (SB3) | crossq (sb3-contrib: batch renormalisation, no target networks); default {algorithm}"),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="SAC minibatch size (default {batch_size})"),
    lab: bool = typer.Option(False, "--lab", help="train on the pointing lab (reciprocal taps between two round targets) instead of typing"),
    reward_step: Optional[float] = typer.Option(None, "--reward-step", help="stage-2 reward paid every control step (default {reward_step})"),
    effort_weight: Optional[float] = typer.Option(None, "--effort-weight", help="both stages: an effort cost of this weight x the sum of the squared commands every control step (User-in-the-Box's neural effort; its default weight 1e-4); default {effort_weight}: none"),
    ent_coef: Optional[float] = typer.Option(None, "--ent-coef", help="initial entropy coefficient, auto-tuned from there (default {ent_coef_init})"),
    snapshot_eval: Optional[int] = typer.Option(None, "--snapshot-eval", help="at the last stage's floor, score candidate snapshots by typing this many built-in phrases (0-30) instead of by the training window's success (default {snapshot_eval_phrases}: the window)"),
    train_past_perfect: bool = typer.Option(False, "--train-past-perfect", help="the last stage runs all its steps even once a kept snapshot scores 100 % at the floor (default: it stops there, since no later snapshot can rank above it)"),
    critic_warmup: Optional[int] = typer.Option(None, "--critic-warmup", help="stage-2 env steps with the actor frozen while the critics learn (default {critic_warmup_steps})"),
    export: Optional[Path] = typer.Option(None, "--export", help="also copy the shipped policy here (with --condition all: EXPORT/<condition>)"),
    force: bool = typer.Option(False, "--force", help="let --export replace a policy already there"),
) -> None:
    """Train a typing policy from nothing; the policy lands in OUT/policy (actor.safetensors + metadata.json)."""
    default = defaults()
    stages = STAGES.get(stage)
    if stages is None:
        raise VkbdError(f"--stage: expected 1, 2 or all, got {stage!r}")
    options = {
        "condition": None if condition == ALL else condition,
        "stages": stages if stage != "all" or not resume else None,
        "steps": _per_stage(steps, "--steps", "env steps"),
        "layout": str(layout) if layout else None, "corpus": str(corpus) if corpus else None,
        "seed": seed, "arm": _arm(default, motor),
        "noise": _noise(default, motor, noise_signal, noise_constant, noise_interval),
        "reward_step": reward_step, "effort_weight": effort_weight, "n_envs": n_envs, "gradient_steps": _per_stage(gradient_steps, "--gradient-steps", "updates per vector step"),
        "learning_rate": learning_rate, "gamma": gamma, "ent_coef_init": ent_coef,
        "critic_warmup_steps": critic_warmup, "torch_threads": threads, "checkpoint_every_s": checkpoint_every,
        "reset_spread": reset_spread, "reset_spread_stages": _stage_list(reset_spread_stages, "--reset-spread-stages"), "episode_end": episode_end, "start_motor": start_motor, "start_motor_stages": _stage_list(start_motor_stages, "--start-motor-stages"), "passage_chars": _passage_chars(passage_chars), "sensory_delay_s": _delays(sensory_delay), "efference_steps": efference_copies, "target_size": target_size, "hidden": _widths(hidden), "critic_hidden": _widths(critic_hidden, "--critic-hidden"), "algorithm": algorithm, "batch_size": batch_size, "lab": lab or None,
        "snapshot_eval_phrases": snapshot_eval, "stop_at_perfect_snapshot": False if train_past_perfect else None,
    }
    given = {k: v for k, v in options.items() if v is not None}
    config_from_options(given)  # every value through TrainConfig's checks before anything is read or written
    if corpus is not None and not corpus.is_file():
        raise VkbdError(f"--corpus: {corpus}: file not found")
    if condition == ALL:
        if resume or init_from is not None:
            raise VkbdError("--condition all trains from nothing; resume or continue each condition's run on its own")
        if export is not None:
            from vkbd.model.compile import CONDITIONS

            for cond in CONDITIONS:
                _check_export(export / cond, force)
        _train_all(out or Path("runs"), export)
        return
    _check_start(stages, resume, init_from)
    if export is not None:
        _check_export(export, force)

    from vkbd.train.checkpoint import RunLock

    run_dir = out or Path("runs") / (condition or default.condition)
    with RunLock(run_dir):
        cfg = _resumed_config(run_dir, given) if resume else _fresh_config(run_dir, given, init_from)
        state, chosen = _run(cfg, resume)
    if export is not None:
        _copy_policy(chosen, export)
    for s, done in state.stage_done.items():
        typer.echo(f"{cfg.condition} stage {s}: {done.steps} steps, tolerance {done.tolerance_m * 1000:.1f} mm, "
                   f"success {done.success_rate:.1%}, {done.wall_s or 0:.0f} s")
    typer.echo(f"policy: {chosen}" + (f" (copied to {export})" if export else ""))


def _passage_chars(text: str | None) -> list[int] | None:
    """--passage-chars 9,20 -> [9, 20] (that MIN <= MAX is TrainConfig's check)."""
    if text is None:
        return None
    return _int_list(text, (2,), f"--passage-chars: expected MIN,MAX such as 9,20, got {text!r}")


def _delays(text: str | None) -> list[float] | None:
    """--sensory-delay P,V: two delays in seconds."""
    if text is None:
        return None
    try:
        vals = [float(t) for t in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 2 or min(vals) < 0:
        raise VkbdError(f"--sensory-delay: expected two delays in seconds, PROPRIOCEPTION,VISION (e.g. 0.05,0.1), got {text!r}")
    return vals


def _widths(hidden: str | None, option: str = "--hidden") -> list[int] | None:
    """--hidden 128,128 -> [128, 128] (that they are positive is TrainConfig's check)."""
    if hidden is None:
        return None
    return _int_list(hidden, (2,), f"{option}: expected two positive widths such as 128,128, got {hidden!r}")


def _arm(default: TrainConfig, motor: str | None) -> dict | None:
    """--motor: the default arm with that actuator."""
    if motor is None:
        return None
    arm = default.arm.model_dump(mode="json")
    return dict(arm, motor=dict(arm["motor"], actuator=motor))


def _noise(default: TrainConfig, motor: str | None, signal_sd: float | None, constant_sd: float | None,
           interval_s: float | None) -> dict | None:
    """--noise-*: the values given, the motor's own noise for the others."""
    from vkbd.env.noise import MotorNoise

    given = {"signal_sd": signal_sd, "constant_sd": constant_sd, "interval_s": interval_s}
    if all(v is None for v in given.values()):
        return None
    base = MotorNoise.for_actuator(motor or default.arm.motor.actuator).model_dump()
    return {k: base[k] if v is None else v for k, v in given.items()}


def _check_start(stages: list[int], resume: bool, init_from: Path | None) -> None:
    """What a run must start from: stage 2 alone continues a run, a new one or one of stage 1."""
    if stages == [2] and init_from is None and not resume:
        raise VkbdError("--stage 2 needs --init-from DIR (a run that trained stage 1) or --resume")
    if init_from is not None and not (init_from / "checkpoint" / "COMPLETE").is_file():
        raise VkbdError(f"--init-from: {init_from} holds no complete training checkpoint")
    if init_from is not None and stages != [2]:
        raise VkbdError("--init-from goes with --stage 2 (it continues a run that trained stage 1)")


def recorded_set_up(config: dict) -> dict:
    """A run's recorded config with what it meant when it was written: a run whose arm records no
    contact time constant was configured before it existed, when MuJoCo's default contact and the
    paper-rule study keyboard were the defaults."""
    from vkbd.model.arm import LEGACY_CONTACT_TIMECONST_S
    from vkbd.paths import layouts_dir

    arm = config.get("arm")
    if not isinstance(arm, dict) or "contact_timeconst_s" in arm:
        return config
    old = dict(config, arm=dict(arm, contact_timeconst_s=LEGACY_CONTACT_TIMECONST_S))
    if old.get("layout") is None:
        old["layout"] = str(layouts_dir() / "dudley2019-hex.json")
    return old


def _resumed_config(run_dir: Path, given: dict) -> TrainConfig:
    """The run's own config, with only what --resume lets change (`merge_resume`)."""
    from vkbd.train.checkpoint import has_checkpoint, read_state

    if not has_checkpoint(run_dir):
        raise VkbdError(f"--resume: no checkpoint in {run_dir}")
    state = RunState.model_validate(read_state(run_dir))
    cfg = config_from_options(merge_resume(dict(recorded_set_up(state.config), out=str(run_dir)), given))
    _check_unfinished(run_dir, state, cfg)
    return cfg


def _fresh_config(run_dir: Path, given: dict, init_from: Path | None) -> TrainConfig:
    from vkbd.train.checkpoint import has_checkpoint

    if has_checkpoint(run_dir):
        raise VkbdError(f"{run_dir}: already holds a training run; use --resume to continue it or choose another --out")
    return config_from_options(dict(given, out=str(run_dir), init_from=str(init_from) if init_from else None))


def _check_unfinished(run_dir: Path, state: RunState, cfg: TrainConfig) -> None:
    """--resume of a run that trained all its stages has nothing to do unless --steps asks for more."""
    last = str(cfg.stages[-1])
    done = state.stage_done.get(last)
    if state.stage_index >= len(cfg.stages) and done and cfg.steps[int(last)] <= done.steps:
        raise VkbdError(f"--resume: {run_dir} has finished training (stage {last}: {done.steps} steps); its "
                        f"policy is in {run_dir / 'policy'}; give --steps N above {done.steps} to train "
                        f"its last stage further")


def _check_export(dst: Path, force: bool) -> None:
    """--export never replaces a policy silently: refused before any training unless --force."""
    held = [n for n in ("actor.safetensors", "metadata.json") if (dst / n).exists()]
    if held and not force:
        raise VkbdError(f"--export {dst}: already holds a policy ({', '.join(held)}); pass --force to replace it, "
                        f"or export elsewhere")
    if dst.exists() and not dst.is_dir():
        raise VkbdError(f"--export {dst}: is a file, not a directory")


def _run(cfg: TrainConfig, resume: bool) -> tuple[RunState, Path]:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from vkbd.train.sac import train

    def _terminate(signum, frame):  # `kill PID` saves a checkpoint too (background jobs ignore SIGINT)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    parent = os.environ.get("VKBD_PARENT_COMMAND")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[info]}"), disable=not sys.stderr.isatty()) as progress:
        try:
            return train(cfg, resume=resume, progress=progress, parent_command=parent.split("\x1f") if parent else None)
        except KeyboardInterrupt:
            progress.stop()
            typer.echo(f"interrupted; checkpoint saved. Continue with: vkbd train --resume --out {cfg.out}", err=True)
            raise typer.Exit(130)


def _copy_policy(src: Path, dst: Path) -> None:
    """Copy a policy directory's two files into `dst` (each written to a temporary name, then renamed)."""
    from vkbd.files import atomic_path

    dst.mkdir(parents=True, exist_ok=True)
    for name in ("actor.safetensors", "metadata.json"):
        with atomic_path(dst / name) as tmp:
            tmp.write_bytes((src / name).read_bytes())


def _train_all(out: Path, export: Path | None) -> None:
    """Both conditions at once: one child `vkbd train` per condition, one core each; same other options."""
    from vkbd.model.compile import CONDITIONS
    from vkbd.train.metadata import command_line

    argv = sys.argv[1:]
    out.mkdir(parents=True, exist_ok=True)
    children = []
    for cond in CONDITIONS:
        args = _replace_option(argv, "--condition", cond)
        args = _replace_option(args, "--out", str(out / cond))
        if export is not None:
            args = _replace_option(args, "--export", str(export / cond))
        env = dict(os.environ, VKBD_PARENT_COMMAND="\x1f".join(command_line()), OMP_NUM_THREADS="1")
        log = open(out / f"{cond}.log", "w")
        typer.echo(f"training {cond} -> {out / cond} (log {out / cond}.log)")
        children.append((cond, subprocess.Popen([sys.executable, "-m", "vkbd", *args], env=env,
                                                stdout=log, stderr=subprocess.STDOUT), log))
    failed = []
    try:
        for cond, proc, log in children:
            if proc.wait() != 0:
                failed.append(cond)
            log.close()
    except KeyboardInterrupt:
        for _, proc, _ in children:
            proc.send_signal(signal.SIGTERM)
        for _, proc, _ in children:
            proc.wait()
        raise typer.Exit(130)
    for cond, _, _ in children:
        tail = (out / f"{cond}.log").read_text().strip().splitlines()[-3:]
        typer.echo("\n".join(tail))
    if failed:
        raise VkbdError(f"training failed for {', '.join(failed)}: see {', '.join(str(out / f'{c}.log') for c in failed)}")


def _replace_option(argv: list[str], flag: str, value: str) -> list[str]:
    out, skip = [], False
    for i, a in enumerate(argv):
        if skip:
            skip = False
            continue
        if a == flag:
            skip = True
            continue
        if a.startswith(flag + "="):
            continue
        out.append(a)
    return out + [flag, value]
