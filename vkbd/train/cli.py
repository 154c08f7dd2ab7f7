"""`vkbd train`: SAC with the two-stage curriculum; checkpoints, --resume, Ctrl-C saves."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Optional

import typer

from vkbd.errors import VkbdError


def _better(best: dict, final: dict) -> bool:
    return (-round(best["tolerance_m"], 6), best["success_rate"]) > (-round(final["tolerance_m"], 6), final["success_rate"])


def train_command(
    condition: str = typer.Option("mid-air", "--condition", help="mid-air | surface"),
    stage: str = typer.Option("all", "--stage", help="1 | 2 | all"),
    steps: Optional[int] = typer.Option(None, "--steps", help="env steps per stage (default: 600k stage 1, 400k stage 2)"),
    layout: Optional[Path] = typer.Option(None, "--layout", help="layout JSON (default: the study keyboard)"),
    corpus: Optional[Path] = typer.Option(None, "--corpus", help="stage-2 text (default: built-in corpus)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out from its checkpoint"),
    out: Optional[Path] = typer.Option(None, "--out", help="run directory (default: runs/<condition>)"),
    seed: int = typer.Option(0, "--seed"),
    n_envs: int = typer.Option(16, "--n-envs", help="arms stepped together in one process"),
    gradient_steps: int = typer.Option(2, "--gradient-steps", help="SAC updates per vector step of n-envs env steps"),
    init_from: Optional[Path] = typer.Option(None, "--init-from", help="start from another run's checkpoint (e.g. a stage-1 run)"),
    init_actor: Optional[Path] = typer.Option(None, "--init-actor", help="with --init-from RUN: take the actor from this exported policy instead"),
    activation_tau: Optional[float] = typer.Option(None, "--activation-tau", help="muscle activation lag of the arm in seconds (first-order; default 0 = instantaneous torque, as the paper)"),
    checkpoint_every: float = typer.Option(300.0, "--checkpoint-every", help="seconds between checkpoints"),
    threads: int = typer.Option(1, "--threads", help="torch threads"),
    learning_rate: Optional[float] = typer.Option(None, "--learning-rate", help="Adam learning rate (actor, critics, entropy); default 3e-4"),
    gamma: Optional[float] = typer.Option(None, "--gamma", help="discount factor; default 0.99"),
    noise_signal: Optional[float] = typer.Option(None, "--noise-signal", help="sd of the signal-dependent motor noise (eq. 1); default: MotorNoise's"),
    noise_constant: Optional[float] = typer.Option(None, "--noise-constant", help="sd of the constant motor noise (eq. 1); default: MotorNoise's"),
    ent_coef: Optional[float] = typer.Option(None, "--ent-coef", help="initial entropy coefficient (auto-tuned from there); default 0.1, or what an --init-from policy ended with"),
    critic_warmup: Optional[int] = typer.Option(None, "--critic-warmup", help="env steps the actor stays frozen while the critics learn (stage 2 / --init-from); default 20000"),
    export: Optional[Path] = typer.Option(None, "--export", help="also copy the final policy here (e.g. policies/mid-air)"),
) -> None:
    """Train a typing policy; the actor-only policy lands in OUT/policy (actor.safetensors + metadata.json)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from vkbd.model.compile import check_condition
    from vkbd.paths import default_layout_path
    from vkbd.train.sac import TrainConfig, train

    check_condition(condition)
    stages = {"1": [1], "2": [2], "all": [1, 2]}.get(stage)
    if stages is None:
        raise VkbdError(f"--stage: expected 1, 2 or all, got {stage!r}")
    if steps is not None and steps <= 0:
        raise VkbdError(f"--steps must be positive, got {steps}")
    if stages == [2] and init_from is None and not resume:
        raise VkbdError("--stage 2 needs --init-from DIR (a stage-1 run) or --resume")
    if corpus is not None and not corpus.is_file():
        raise VkbdError(f"--corpus: {corpus}: file not found")
    if init_from is not None and not (init_from / "checkpoint" / "nets.pt").is_file() \
            and not (init_from / "metadata.json").is_file():
        raise VkbdError(f"--init-from: {init_from} holds neither a training checkpoint nor a policy")
    if init_actor is not None and (init_from is None or not (init_actor / "metadata.json").is_file()):
        raise VkbdError("--init-actor needs --init-from RUN and a policy directory (actor.safetensors + metadata.json)")
    for name, value in (("--noise-signal", noise_signal), ("--noise-constant", noise_constant),
                        ("--learning-rate", learning_rate), ("--ent-coef", ent_coef),
                        ("--activation-tau", activation_tau)):
        if value is not None and (value < 0 or (value == 0 and name in ("--learning-rate", "--ent-coef"))):
            raise VkbdError(f"{name} must be positive, got {value}")
    base = TrainConfig()
    saved = {}
    ckpt_state = (out or Path("runs") / condition) / "checkpoint" / "state.json"
    if resume and ckpt_state.is_file():  # --resume keeps the run's own settings unless a flag overrides them
        saved = json.loads(ckpt_state.read_text()).get("config", {})
    noise = dict(saved.get("noise", base.noise.model_dump()))
    if noise_signal is not None:
        noise["signal_sd"] = noise_signal
    if noise_constant is not None:
        noise["constant_sd"] = noise_constant

    def pick(value, key):
        return value if value is not None else saved.get(key, getattr(base, key))

    defaults = base.steps
    cfg = TrainConfig(
        condition=condition, stages=stages,
        steps={s: (steps if steps is not None else defaults[s]) for s in (1, 2)},
        layout=str(layout or default_layout_path()), corpus=str(corpus) if corpus else None,
        out=str(out or Path("runs") / condition), seed=seed, n_envs=n_envs, gradient_steps=gradient_steps,
        init_from=str(init_from) if init_from else None, init_actor=str(init_actor) if init_actor else None, checkpoint_every_s=checkpoint_every, torch_threads=threads,
        learning_rate=pick(learning_rate, "learning_rate"), gamma=pick(gamma, "gamma"), noise=noise,
        ent_coef_init=pick(ent_coef, "ent_coef_init"), critic_warmup_steps=pick(critic_warmup, "critic_warmup_steps"),
        activation_tau_s=pick(activation_tau, "activation_tau_s"),
    )
    import signal

    def _terminate(signum, frame):  # `kill PID` saves a checkpoint too (background jobs ignore SIGINT)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[info]}")) as progress:
        try:
            state = train(cfg, resume=resume, progress=progress)
        except KeyboardInterrupt:
            progress.stop()
            typer.echo(f"interrupted; checkpoint saved. Continue with: vkbd train --resume --out {cfg.out} "
                       f"--condition {condition} --stage {stage}", err=True)
            raise typer.Exit(130)
    policy_dir = Path(cfg.out) / "policy"
    best = Path(cfg.out) / "best-policy"
    if best.is_dir() and state.get("best") and _better(state["best"], state["stage_done"][str(stages[-1])]):
        policy_dir = best  # SAC can degrade late in a stage: ship the best snapshot, not the last weights
    if export is not None:
        export.mkdir(parents=True, exist_ok=True)
        for f in policy_dir.iterdir():
            shutil.copy2(f, export / f.name)
    for s, done in state["stage_done"].items():
        typer.echo(f"stage {s}: {done['steps']} steps, tolerance {done['tolerance_m'] * 1000:.1f} mm, "
                   f"success {done['success_rate']:.1%}")
    typer.echo(f"policy: {policy_dir}" + (f" (copied to {export})" if export else ""))
