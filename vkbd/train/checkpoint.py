"""The one place that knows a run directory's checkpoint layout.

    RUN/checkpoint/      nets.pt (torch tensors only, loaded with weights_only=True), replay.npz (no pickle),
                         state.json (curriculum, counters, config), COMPLETE (written last)
    RUN/checkpoint.tmp/  the next checkpoint while it is written
    RUN/checkpoint.old/  the previous one while the two are swapped
    RUN/.lock            held (flock) by the trainer using the run

A kill at any moment leaves a directory `recover` turns back into one checkpoint: the newest complete one.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from vkbd.errors import VkbdError
from vkbd.train.sb3_compat import set_update_count, update_count

COMPLETE = "COMPLETE"
_BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def checkpoint_dir(run: Path) -> Path:
    return run / "checkpoint"


def _complete(path: Path) -> bool:
    return (path / COMPLETE).is_file()


def recover(run: Path) -> None:
    """Finish a swap a kill interrupted: keep the newest complete checkpoint, drop the rest."""
    final, tmp, old = checkpoint_dir(run), run / "checkpoint.tmp", run / "checkpoint.old"
    if not _complete(final):
        for candidate in (tmp, old):  # tmp is newer than old
            if _complete(candidate):
                shutil.rmtree(final, ignore_errors=True)
                candidate.rename(final)
                break
    for leftover in (tmp, old):
        shutil.rmtree(leftover, ignore_errors=True)


def has_checkpoint(run: Path) -> bool:
    return any(_complete(p) for p in (checkpoint_dir(run), run / "checkpoint.tmp", run / "checkpoint.old"))


def read_state(run: Path) -> dict:
    recover(run)
    return json.loads((checkpoint_dir(run) / "state.json").read_text())


def save_checkpoint(run: Path, model: SAC, state: dict) -> None:
    """Write into a fresh folder, mark it complete, then swap it in."""
    final, tmp, old = checkpoint_dir(run), run / "checkpoint.tmp", run / "checkpoint.old"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    nets = {"policy": model.policy.state_dict(),
            "actor_opt": model.actor.optimizer.state_dict(),
            "critic_opt": model.critic.optimizer.state_dict(),
            "log_ent_coef": model.log_ent_coef.detach().clone(),
            "ent_opt": model.ent_coef_optimizer.state_dict()}
    torch.save(nets, tmp / "nets.pt")
    save_buffer(model.replay_buffer, tmp / "replay.npz")
    state = dict(state, num_timesteps=int(model.num_timesteps), n_updates=update_count(model))
    (tmp / "state.json").write_text(json.dumps(state, indent=2))
    (tmp / COMPLETE).write_text("")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def save_buffer(rb, path: Path) -> None:
    """The replay buffer's filled rows only: a short run's checkpoint is as large as its transitions, not
    as the buffer's capacity (300k transitions, about 110 MB, whatever the run's length)."""
    used = rb.buffer_size if rb.full else rb.pos
    np.savez(path, **{f: getattr(rb, f)[:used] for f in _BUFFER_FIELDS}, pos=np.array(rb.pos),
             full=np.array(rb.full))


def load_buffer(rb, path: Path) -> None:
    """What save_buffer wrote, back into a buffer of the same capacity (rows beyond stay as allocated)."""
    with np.load(path, allow_pickle=False) as z:
        for name in _BUFFER_FIELDS:
            saved = z[name]
            getattr(rb, name)[:len(saved)] = saved
        rb.pos, rb.full = int(z["pos"]), bool(z["full"])


def _load_optimizer(optimizer: torch.optim.Optimizer, saved: dict) -> None:
    """The saved moments and step counts; how the optimiser steps (fused or not) stays as built, so a
    checkpoint written by a run without the fused update resumes with it."""
    fused = [group.get("fused") for group in optimizer.param_groups]
    optimizer.load_state_dict(saved)
    for group, f in zip(optimizer.param_groups, fused):
        group["fused"] = f


def load_checkpoint(ckpt: Path, model: SAC, with_buffer: bool = True) -> dict:
    """Networks, optimisers, entropy coefficient (and the replay buffer and counters) from `ckpt`."""
    nets = torch.load(ckpt / "nets.pt", weights_only=True)
    model.policy.load_state_dict(nets["policy"])
    _load_optimizer(model.actor.optimizer, nets["actor_opt"])
    _load_optimizer(model.critic.optimizer, nets["critic_opt"])
    with torch.no_grad():
        model.log_ent_coef.copy_(nets["log_ent_coef"])
    model.ent_coef_optimizer.load_state_dict(nets["ent_opt"])
    state = json.loads((ckpt / "state.json").read_text())
    if with_buffer:
        load_buffer(model.replay_buffer, ckpt / "replay.npz")
        model.num_timesteps = state["num_timesteps"]
        set_update_count(model, state["n_updates"])
    return state


class RunLock:
    """An exclusive lock on a run directory for as long as a trainer uses it (released when the process
    ends, however it ends)."""

    def __init__(self, run: Path):
        self.path = run / ".lock"
        self.fh = None
        self.created = False

    def __enter__(self) -> "RunLock":
        self.created = not self.path.parent.exists()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "a+")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.seek(0)
            holder = self.fh.read().strip() or "another process"
            self.fh.close()
            raise VkbdError(f"{self.path.parent}: in use by a running 'vkbd train' (pid {holder}); "
                            "wait for it or choose another --out") from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(str(os.getpid()))
        self.fh.flush()
        return self

    def __exit__(self, *exc) -> None:
        if self.fh is None:
            return
        run = self.path.parent
        if self.created and [p.name for p in run.iterdir()] == [self.path.name]:
            self.path.unlink()  # a run that wrote nothing (it failed first) leaves no directory behind
            run.rmdir()
        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()
