"""`vkbd train`: parse options into a TrainConfig and run it (vkbd.train.sac); `--condition all` trains both
shipped conditions at once, one process and one core each."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Optional

import typer

from vkbd.errors import VkbdError

ALL = "all"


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
            flag = "--" + key.replace("_", "-")
            raise VkbdError(f"--resume: {flag} {value!r} contradicts the run's own setting {saved.get(key)!r} "
                            f"(config.json); resume without it, or train a new run in another --out")
    return merged


def _positive(name: str, value, allow_zero: bool = False) -> None:
    if value is not None and (value < 0 or (value == 0 and not allow_zero)):
        raise VkbdError(f"{name} must be {'non-negative' if allow_zero else 'positive'}, got {value}")


def train_command(
    condition: Optional[str] = typer.Option(None, "--condition", help="mid-air | surface | all (both, in parallel, one core each); default mid-air"),
    stage: str = typer.Option("all", "--stage", help="1 | 2 | all"),
    steps: Optional[int] = typer.Option(None, "--steps", help="env steps per stage (default: 400k stage 1, which stops at convergence, 1.2M stage 2)"),
    layout: Optional[Path] = typer.Option(None, "--layout", help="layout JSON (default: the study keyboard)"),
    corpus: Optional[Path] = typer.Option(None, "--corpus", help="stage-2 text (default: built-in corpus)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out as it was configured"),
    out: Optional[Path] = typer.Option(None, "--out", help="run directory (default: runs/<condition>; with --condition all: OUT/<condition>)"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    motor: Optional[str] = typer.Option(None, "--motor", help="second-order (muscle-like activation, default) | instant (the paper's torque motors)"),
    n_envs: Optional[int] = typer.Option(None, "--n-envs", help="arms stepped together in one process (default 16)"),
    gradient_steps: Optional[int] = typer.Option(None, "--gradient-steps", help="SAC updates per vector step of n-envs env steps (default 2)"),
    init_from: Optional[Path] = typer.Option(None, "--init-from", help="--stage 2: start from the checkpoint of a run that trained stage 1"),
    checkpoint_every: Optional[float] = typer.Option(None, "--checkpoint-every", help="seconds between checkpoints (default 300)"),
    threads: Optional[int] = typer.Option(None, "--threads", help="torch threads (default 1)"),
    learning_rate: Optional[float] = typer.Option(None, "--learning-rate", help="Adam learning rate (default 3e-4)"),
    gamma: Optional[float] = typer.Option(None, "--gamma", help="discount factor in (0, 1) (default 0.99)"),
    noise_signal: Optional[float] = typer.Option(None, "--noise-signal", help="sd of the signal-dependent motor noise (default: the motor model's)"),
    noise_constant: Optional[float] = typer.Option(None, "--noise-constant", help="sd of the constant motor noise (default: the motor model's)"),
    noise_interval: Optional[float] = typer.Option(None, "--noise-interval", help="seconds each motor-noise draw is held (default: the motor model's)"),
    reset_spread: Optional[float] = typer.Option(None, "--reset-spread", help="share of phrases starting from a random posture and motor state (default 0)"),
    hidden: Optional[str] = typer.Option(None, "--hidden", help="hidden layer widths of actor and critics, e.g. 128,128 (default 256,256)"),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="SAC minibatch size (default 256)"),
    lab: bool = typer.Option(False, "--lab", help="train on the pointing lab (reciprocal taps between two round targets) instead of typing"),
    reward_step: Optional[float] = typer.Option(None, "--reward-step", help="stage-2 reward paid every control step (default -0.1)"),
    ent_coef: Optional[float] = typer.Option(None, "--ent-coef", help="initial entropy coefficient, auto-tuned from there (default 0.1)"),
    critic_warmup: Optional[int] = typer.Option(None, "--critic-warmup", help="stage-2 env steps with the actor frozen while the critics learn (default 20000)"),
    export: Optional[Path] = typer.Option(None, "--export", help="also copy the shipped policy here (with --condition all: EXPORT/<condition>)"),
    force: bool = typer.Option(False, "--force", help="let --export replace a policy already there"),
) -> None:
    """Train a typing policy from nothing; the policy lands in OUT/policy (actor.safetensors + metadata.json)."""
    from vkbd.model.compile import check_condition

    if condition is not None and condition != ALL:
        check_condition(condition)
    stages = {"1": [1], "2": [2], "all": [1, 2]}.get(stage)
    if stages is None:
        raise VkbdError(f"--stage: expected 1, 2 or all, got {stage!r}")
    if motor is not None and motor not in ("instant", "second-order"):
        raise VkbdError(f"--motor: expected instant or second-order, got {motor!r}")
    for name, value in (("--steps", steps), ("--n-envs", n_envs), ("--threads", threads),
                        ("--gradient-steps", gradient_steps), ("--checkpoint-every", checkpoint_every),
                        ("--learning-rate", learning_rate), ("--ent-coef", ent_coef),
                        ("--noise-interval", noise_interval), ("--batch-size", batch_size)):
        _positive(name, value)
    for name, value in (("--noise-signal", noise_signal), ("--noise-constant", noise_constant),
                        ("--critic-warmup", critic_warmup)):
        _positive(name, value, allow_zero=True)
    if reset_spread is not None and not 0 <= reset_spread <= 1:
        raise VkbdError(f"--reset-spread must lie in [0, 1], got {reset_spread}")
    widths = None
    if hidden is not None:
        try:
            widths = [int(w) for w in hidden.split(",")]
        except ValueError:
            widths = []
        if len(widths) != 2 or min(widths) <= 0:
            raise VkbdError(f"--hidden: expected two positive widths such as 128,128, got {hidden!r}")
    if gamma is not None and not 0 < gamma < 1:
        raise VkbdError(f"--gamma must lie in (0, 1), got {gamma}")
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
    if stages == [2] and init_from is None and not resume:
        raise VkbdError("--stage 2 needs --init-from DIR (a run that trained stage 1) or --resume")
    if init_from is not None and not (init_from / "checkpoint" / "COMPLETE").is_file():
        raise VkbdError(f"--init-from: {init_from} holds no complete training checkpoint")
    if init_from is not None and stages != [2]:
        raise VkbdError("--init-from goes with --stage 2 (it continues a run that trained stage 1)")
    if export is not None:
        _check_export(export, force)

    from vkbd.paths import default_layout_path
    from vkbd.train.checkpoint import RunLock, has_checkpoint, read_state
    from vkbd.train.config import TrainConfig
    from vkbd.train.state import RunState

    run_dir = out or Path("runs") / (condition or "mid-air")
    noise = None
    if noise_signal is not None or noise_constant is not None or noise_interval is not None:
        from vkbd.env.noise import MotorNoise
        from vkbd.model.actuator import MotorModel

        base_noise = MotorNoise.for_actuator(motor or MotorModel().actuator)
        noise = {"signal_sd": base_noise.signal_sd if noise_signal is None else noise_signal,
                 "constant_sd": base_noise.constant_sd if noise_constant is None else noise_constant,
                 "interval_s": base_noise.interval_s if noise_interval is None else noise_interval}
    arm = None
    if motor is not None:
        from vkbd.model.arm import ArmConfig

        arm = ArmConfig().model_dump(mode="json")
        arm["motor"] = dict(arm["motor"], actuator=motor)
    overrides = {
        "condition": condition, "stages": stages if stage != "all" or not resume else None,
        "steps": {s: steps for s in (1, 2)} if steps is not None else None,
        "layout": str(layout) if layout else None, "corpus": str(corpus) if corpus else None,
        "seed": seed, "arm": arm, "noise": noise, "reward_step": reward_step, "n_envs": n_envs,
        "gradient_steps": gradient_steps, "learning_rate": learning_rate, "gamma": gamma,
        "ent_coef_init": ent_coef, "critic_warmup_steps": critic_warmup, "torch_threads": threads,
        "checkpoint_every_s": checkpoint_every, "reset_spread": reset_spread, "hidden": widths,
        "batch_size": batch_size, "lab": lab or None,
    }
    with RunLock(run_dir):
        if resume:
            if not has_checkpoint(run_dir):
                raise VkbdError(f"--resume: no checkpoint in {run_dir}")
            state = RunState.model_validate(read_state(run_dir))
            saved = dict(state.config, out=str(run_dir))
            cfg = TrainConfig(**merge_resume(saved, overrides))
            _check_unfinished(run_dir, state, cfg)
        else:
            if has_checkpoint(run_dir):
                raise VkbdError(f"{run_dir}: already holds a training run; use --resume to continue it or choose another --out")
            fresh = {k: v for k, v in overrides.items() if v is not None}
            fresh.setdefault("layout", str(default_layout_path()))
            cfg = TrainConfig(out=str(run_dir), init_from=str(init_from) if init_from else None, **fresh)
        state, chosen = _run(cfg, resume)
    if export is not None:
        _copy_policy(chosen, export)
    for s, done in state.stage_done.items():
        typer.echo(f"{cfg.condition} stage {s}: {done.steps} steps, tolerance {done.tolerance_m * 1000:.1f} mm, "
                   f"success {done.success_rate:.1%}, {done.wall_s or 0:.0f} s")
    typer.echo(f"policy: {chosen}" + (f" (copied to {export})" if export else ""))


def _check_unfinished(run_dir: Path, state, cfg) -> None:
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


def _run(cfg, resume: bool):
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
