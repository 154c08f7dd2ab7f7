"""Where a keystroke's time goes, per condition: contact, lift-off and approach; and the movement's shape.

    python benchmarks/keystroke_phases.py [--policies DIR] [--phrases FILE] [--limit 100] [--hands 1]

Each keystroke is the interval from one hit to the next, split at 2 ms resolution into
- contact: from the hit until the keys are left (the press and release): on a fingertip keyboard until
  the fingertip is back above the key plane, with the paper's press rule until the arm touches nothing,
- lift-off: from there until the fingertip is clear of the keys (the lift-off rule: 5 mm above them),
- approach: from there to the next hit.
Also the share of key-to-key movements whose fingertip speed profile (sampled every 20 ms control
step, smoothed over 3 samples) has a single peak above a fifth of its maximum, and the mean peak speed.
Runs DIR/mid-air and DIR/surface (default: the shipped policies) on the same phrases (right arm unless
--hands 2).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from vkbd.env.core import TypingBatch
from vkbd.env.press import Keypad
from vkbd.layout import default_layout
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import phrase_jobs, run_batches
from vkbd.simulate.hands import LEFT, RIGHT
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"


def off_the_keys(keypad: Keypad, d) -> bool:
    """Has the press left the keys: the fingertip above the key plane (fingertip presses), or the arm
    touching nothing (the paper's rule)?"""
    if keypad.fingertip:
        return float(d.site_xpos[keypad.index.fingertip_site] @ keypad.normal) > keypad.touch_at
    return d.ncon == 0


def instrument(events: dict) -> None:
    """Record, per (batch, slot, phrase, character), when contact ended and when the arm was armed again.

    The batch's fast path checks a disarmed fingertip only when it rises 5 mm clear, so the fingertip's
    return above the plane would go unseen: while disarmed, every physics step is checked (the fast path
    and the full check agree on every step, so the traces stay the same)."""
    original, band = TypingBatch.register_contacts, Keypad.idle_band

    def every_step_while_disarmed(self, s):
        return (np.inf, -np.inf) if not s.armed else band(self, s)

    def recording(self, i, t_s):
        s, d = self.state[i], self.datas[i]
        was_armed = s.armed
        hit = original(self, i, t_s)
        if not was_armed:
            key = (id(self), i, s.serial, s.pos)
            ev = events[key]
            if "contact_end" not in ev and off_the_keys(self.keyboards[s.keyboard].keypad, d):
                ev["contact_end"] = t_s
            if s.armed and "armed" not in ev:
                ev["armed"] = t_s
        return hit

    Keypad.idle_band = every_step_while_disarmed
    TypingBatch.register_contacts = recording


def single_peaked(speed: np.ndarray) -> bool:
    v = np.convolve(speed, np.ones(3) / 3, mode="same") if len(speed) >= 3 else speed
    if len(v) < 3 or v.max() <= 0:
        return True
    above = v > 0.2 * v.max()
    peaks = [k for k in range(1, len(v) - 1) if v[k] >= v[k - 1] and v[k] > v[k + 1] and above[k]]
    return len(peaks) <= 1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policies", type=Path, default=None, help="directory with mid-air/ and surface/ policies")
    p.add_argument("--phrases", type=Path, default=SHARED if SHARED.is_file() else BUILTIN_PHRASES)
    p.add_argument("--limit", type=int, default=100)
    p.add_argument("--hands", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--condition", choices=("mid-air", "surface", "both"), default="both")
    args = p.parse_args()
    phrases, _, _ = read_phrases(args.phrases, default_layout(), lowercase=True, skip_unsupported=True)
    phrases = phrases[:args.limit]
    events_hook = defaultdict(dict)
    instrument(events_hook)
    print(f"{len(phrases)} phrases of {args.phrases.name}, hands={args.hands}; ms, mean (median)")
    print(f"{'condition':<9} {'n':>6} {'contact':>14} {'lift-off':>14} {'approach':>14} {'keystroke':>14} "
          f"{'single-peak':>11} {'peak m/s':>8}")
    for condition in (("mid-air", "surface") if args.condition == "both" else (args.condition,)):
        events_hook.clear()
        r = measure(condition, phrases, args.hands, args.seed, events_hook, args.policies)
        cells = " ".join(f"{r[k][0]:7.0f} ({r[k][1]:4.0f})" for k in ("contact", "lift-off", "approach", "keystroke"))
        print(f"{condition:<9} {r['n']:>6} {cells} {r['single_peak_share']:11.0%} {r['peak_speed_m_s']:8.2f}")


def measure(condition: str, phrases: list[str], hands: int, seed: int, events: dict, policies: Path | None = None) -> dict:
    """Phase durations (mean, median), the single-peak share and the mean peak speed of one condition."""
    lay = default_layout()
    policy = load_policy(policies / condition if policies else shipped_policy_dir(condition), condition)
    jobs, seeds = phrase_jobs(lay, phrases, hands, seed)
    paths: dict = {}
    episodes = run_batches(lay, policy, jobs, seeds, paths=paths)
    by_job: dict = defaultdict(dict)
    order: list = []
    for (bid, slot, serial, pos), ev in events.items():  # batches in the order they were created
        if bid not in order:
            order.append(bid)
        by_job[(bid, serial)][pos] = ev
    phases = {"contact": [], "lift-off": [], "approach": [], "keystroke": []}
    single, peaks = [], []
    hands_used = [hh for hh in (RIGHT, LEFT) if jobs[hh]]
    for h, hand in enumerate(hands_used):
        bid = order[h] if h < len(order) else None
        for j, job in enumerate(episodes[hand]):
            evs = by_job.get((bid, j), {})
            t_end = np.cumsum([ep.duration_s for ep in job])
            pts = np.array(paths[hand][j]) if paths[hand][j] else np.zeros((0, 3))
            for k in range(1, len(job)):
                ep, prev = job[k], job[k - 1]
                ev = evs.get(k, {})
                if ep.key < 0 or prev.key < 0 or "armed" not in ev or "contact_end" not in ev:
                    continue
                total = ep.duration_s * 1000
                phases["contact"].append(ev["contact_end"] * 1000)
                phases["lift-off"].append((ev["armed"] - ev["contact_end"]) * 1000)
                phases["approach"].append(total - ev["armed"] * 1000)
                phases["keystroke"].append(total)
                a, b = int(round(t_end[k - 1] / 0.02)), int(round(t_end[k] / 0.02))
                seg = pts[a:b + 1]
                if len(seg) >= 3:
                    speed = np.linalg.norm(np.diff(seg, axis=0), axis=1) / 0.02
                    single.append(single_peaked(speed))
                    peaks.append(speed.max())
    out = {name: (float(np.mean(v)), float(np.median(v))) for name, v in phases.items() if v}
    out["n"] = len(phases["keystroke"])
    out["single_peak_share"] = float(np.mean(single)) if single else float("nan")
    out["peak_speed_m_s"] = float(np.mean(peaks)) if peaks else float("nan")
    return out


if __name__ == "__main__":
    main()
