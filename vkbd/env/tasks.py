"""The two tasks of the curriculum (Sect. 3.5), each with its named reward terms and its outcome.

A task sees the physics only through what the batch hands it (fingertip, target, the hit of this control
step, elapsed steps) and decides the reward and whether the episode (one character) is over.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Outcome:
    reward: float
    terms: dict[str, float] = field(default_factory=dict)
    done: bool = False  # the episode ended by the task's own rule (reach / hit)
    success: bool = False
    terminal_timeout: bool = False  # running out of time is itself a terminal outcome (no bootstrap)


class ReachTask:
    """Stage 1: bring the fingertip into a sphere of the current tolerance around the target key's centre
    (around the point where the fingertip sphere's centre is when it touches that centre: on a surface it
    cannot come closer, so a tolerance below the fingertip radius would otherwise be unreachable).

    Every step pays -distance_weight x distance (m); entering the sphere pays reach_bonus and ends the
    episode; 3 s without it is a time-limit truncation (the state is not terminal).
    """

    def __init__(self, distance_weight: float, reach_bonus: float):
        self.distance_weight, self.reach_bonus = distance_weight, reach_bonus

    @property
    def max_return(self) -> float:
        return self.reach_bonus

    def outcome(self, tip: np.ndarray, target_pos: np.ndarray, tolerance: float, hit, timed_out: bool) -> Outcome:
        dist = float(np.linalg.norm(target_pos - tip))
        reached = dist < tolerance
        r_dist = -self.distance_weight * dist
        r_bonus = self.reach_bonus if reached else 0.0
        return Outcome(r_dist + r_bonus, {"distance": dist, "reward_distance": r_dist, "reward_bonus": r_bonus},
                       done=reached, success=reached)


class HitTask:
    """Stage 2, the paper's hit-based reward: the first key contact after a lift-off ends the episode (or,
    with `episode_end` release, the release that follows it: `release_outcome`).

    reward_step every step; reward_correct for a hit whose key centre lies within the tolerance of the
    target's centre, reward_wrong for any other hit and for no hit within the time limit. The time limit
    is terminal: bootstrapping through it let the critic drift upwards without bound in the hit-free
    states a degrading policy visits.
    """

    def __init__(self, reward_step: float, reward_correct: float, reward_wrong: float):
        self.reward_step, self.reward_correct, self.reward_wrong = reward_step, reward_correct, reward_wrong

    @property
    def max_return(self) -> float:
        return self.reward_correct

    def outcome(self, tip: np.ndarray, target_pos: np.ndarray, tolerance: float, hit, timed_out: bool) -> Outcome:
        r_hit = 0.0
        if hit is not None:
            r_hit = self.reward_correct if hit.correct else self.reward_wrong
        elif timed_out:
            r_hit = self.reward_wrong
        return Outcome(self.reward_step + r_hit, {"reward_step": self.reward_step, "reward_hit": r_hit},
                       done=hit is not None, success=hit is not None and hit.correct,
                       terminal_timeout=hit is None and timed_out)

    def release_outcome(self, armed: bool, pressed_correct: bool, timed_out: bool) -> Outcome:
        """After a press whose episode runs until the release: reward_step until the fingertip is armed
        again; a hand not released within the time limit is a wrong outcome, as a missing press is."""
        r_hit = self.reward_wrong if timed_out and not armed else 0.0
        return Outcome(self.reward_step + r_hit, {"reward_step": self.reward_step, "reward_hit": r_hit},
                       done=armed, success=armed and pressed_correct, terminal_timeout=timed_out and not armed)
