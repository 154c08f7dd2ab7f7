"""What a run reports while it trains: RUN/events.log, RUN/log.csv and the terminal's progress bar."""

from __future__ import annotations

import csv
from pathlib import Path

from vkbd.env.curriculum import Curriculum

SB3_COLUMNS = ("ent_coef", "critic_loss", "actor_loss")  # read from SB3's logger as train/<name>


class RunLog:
    """events.log: one line per event (curriculum steps, stage starts and ends); log.csv: one row per
    `log_every_steps`."""

    def __init__(self, out: Path):
        self.out = out

    def event(self, wall_s: float, step: int, stage: int | None, text: str) -> None:
        with open(self.out / "events.log", "a") as fh:
            fh.write(f"{wall_s:8.0f}s step {step:>9} stage {stage}: {text}\n")

    def row(self, *, wall_s: float, step: int, stage: int, stage_step: int, curriculum: Curriculum,
            steps_per_s: float, sb3_values: dict) -> None:
        path = self.out / "log.csv"
        new = not path.exists()
        row = {"wall_s": round(wall_s, 1), "step": int(step), "stage": stage, "stage_step": stage_step,
               "tolerance_m": round(curriculum.tolerance, 5), "success_rate": round(curriculum.success_rate, 4),
               "steps_per_s": round(steps_per_s, 1),
               **{name: sb3_values.get(f"train/{name}", float("nan")) for name in SB3_COLUMNS}}
        with open(path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)


class StageProgress:
    """One progress bar per stage on a rich `Progress` (nothing without one)."""

    def __init__(self, progress=None):
        self.progress = progress
        self.task_id = None

    def start(self, description: str, total: int, completed: int) -> None:
        if self.progress is None:
            return
        if self.task_id is not None:
            self.progress.remove_task(self.task_id)
        self.task_id = self.progress.add_task(description, total=total, completed=completed, info="")

    def update(self, completed: int, steps_per_s: float, curriculum: Curriculum) -> None:
        if self.progress is None:
            return
        self.progress.update(self.task_id, completed=completed,
                             info=f"{steps_per_s:5.0f} steps/s  tol {curriculum.tolerance * 1000:6.1f} mm  "
                                  f"success {curriculum.success_rate:5.1%}")
