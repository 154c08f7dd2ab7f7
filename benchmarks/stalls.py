"""Why hands stall: the state of the arm at every character that timed out (no press within the episode).

    python benchmarks/stalls.py [--policies DIR] [--layout FILE] [--phrases FILE] [--limit 60] [--hands 2] [--seed 13]

Runs DIR/mid-air and DIR/surface (default: the shipped policies) on the same phrases (lower-cased, the
MacKenzie & Soukoreff set when ../shared has it) and, for each character that timed out, records at the
moment of the timeout: armed (may a press register), fingertip height above the keys, which arm bodies
touch the keyboard, joints within 2 degrees of a limit (how many, and which), activations beyond 0.95 of the peak, the
fingertip's distance to the target, and the key typed before; and, for every press, how far the fingertip
goes past the key plane in the 200 ms after it. Prints one summary per condition; the
last line per condition is `stalled_chars=... stalled_phrases=...`.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from vkbd.env.core import TypingBatch
from vkbd.env.press import LIFT_OFF_M
from vkbd.layout import default_layout, load_layout
from vkbd.model import constants as C
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import phrase_jobs, run_batches
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"
LIMIT_MARGIN_RAD = np.radians(2.0)


def height_mm(batch: TypingBatch, i: int) -> float:
    """Slot i's fingertip centre above the point where the fingertip sphere meets the key plane (mm)."""
    keypad = batch.keyboards[batch.state[i].keyboard].keypad
    return 1000 * (float(batch.fingertip(i) @ keypad.normal) - keypad.touch_at)


def touching_bodies(model, d, keypad) -> tuple[str, ...]:
    """The arm bodies in contact with the keyboard (keys or surface), by name."""
    if d.ncon == 0:
        return ()
    geom, pairs = keypad._arm_keyboard_pairs(d)
    arm = keypad.index.geom_is_arm
    names = {model.body(int(model.geom_bodyid[g])).name for a, b in geom[pairs] for g in (a, b) if arm[g]}
    return tuple(sorted(names))


AFTER_PRESS_STEPS = 10  # control steps (200 ms) after a press in which its overshoot is measured


def instrument_heights(after_press: list, stall_peaks: list) -> None:
    """Record the fingertip's height above the keys every control step: its lowest point in the
    AFTER_PRESS_STEPS after each press (how far a press overshoots the key plane), and its highest point
    during each character that timed out."""
    original = TypingBatch.step

    def stepping(self, actions, active=None):
        out = original(self, actions, active)
        track = self.__dict__.setdefault("_heights", {})
        pressed = {h.env for h in out[4]}
        for i, s in enumerate(self.state):
            if s.finished or s.sequence is None:
                continue
            h = height_mm(self, i)
            low, left, peak = track.get(i, (np.inf, 0, -np.inf))
            if left:
                low, left = min(low, h), left - 1
                if not left:
                    after_press.append(low)
            if i in pressed:
                low, left, peak = np.inf, AFTER_PRESS_STEPS, -np.inf
            peak = max(peak, h)
            if out[1][i] and "hit" not in out[3][i]:  # a character that timed out
                stall_peaks.append(peak)
            if out[1][i] or out[2][i]:
                peak = -np.inf
            track[i] = (low, left, peak)
        return out

    TypingBatch.step = stepping


def instrument(records: list) -> None:
    """Record the arm's state whenever an episode ends without a press."""
    original = TypingBatch._end_episode

    def recording(self, i, out, hit, info):
        if hit is None and self.task.stage == 2:
            s, d = self.state[i], self.datas[i]
            kb = self.keyboards[s.keyboard]
            q = d.qpos[self.index.joint_qpos]
            lo, hi = self.index.joint_range.T
            tip = self.fingertip(i)
            records.append(dict(
                batch=id(self), serial=s.serial, pos=s.pos, armed=bool(s.armed),
                height_mm=height_mm(self, i),
                touching=kb.keypad.touching(d), touching_bodies=touching_bodies(kb.model, d, kb.keypad),
                at_limit=int(np.sum((q - lo < LIMIT_MARGIN_RAD) | (hi - q < LIMIT_MARGIN_RAD))),
                limit_joints=[name for name, at in zip(C.JOINT_NAMES, (q - lo < LIMIT_MARGIN_RAD) |
                                                         (hi - q < LIMIT_MARGIN_RAD)) if at],
                saturated=int(np.sum(np.abs(self.activation[i]) > 0.95)),
                distance_mm=1000 * float(np.linalg.norm(kb.reach_pos[self.target(i)] - tip)),
                previous=self.layout.keys[int(s.sequence[s.pos - 1])].label if s.pos > 0 else "(start)"))
        return original(self, i, out, hit, info)

    TypingBatch._end_episode = recording


def measure(condition: str, phrases: list[str], hands: int, seed: int, policies: Path | None,
            layout) -> None:
    policy = load_policy((policies / condition) if policies else shipped_policy_dir(condition), condition)
    jobs, seeds = phrase_jobs(layout, phrases, hands, seed)
    records: list = []
    after_press: list = []
    stall_peaks: list = []
    originals = TypingBatch.step, TypingBatch._end_episode
    instrument(records)
    instrument_heights(after_press, stall_peaks)
    try:
        run_batches(layout, policy, jobs, seeds)
    finally:  # a second condition of the same run must not step through this one's wrappers as well
        TypingBatch.step, TypingBatch._end_episode = originals
    n_chars = sum(len(j) for js in jobs.values() for j in js)
    n_jobs = sum(len(js) for js in jobs.values())
    stalled_jobs = {(r["batch"], r["serial"]) for r in records}
    print(f"== {condition} ({policy.name}): {len(records)} of {n_chars} characters timed out, "
          f"in {len(stalled_jobs)} of {n_jobs} per-hand jobs")
    if records:
        def mean(k):
            return float(np.mean([r[k] for r in records]))
        print(f"   armed {mean('armed'):.0%}  touching {mean('touching'):.0%}  fingertip height "
              f"{np.median([r['height_mm'] for r in records]):.0f} mm (median)  joints at a limit "
              f"{mean('at_limit'):.1f} of {C.N_JOINTS}  saturated activations {mean('saturated'):.1f}  "
              f"distance to target {np.median([r['distance_mm'] for r in records]):.0f} mm (median)")
        first = {}
        for r in records:
            k = (r["batch"], r["serial"])
            if k not in first or r["pos"] < first[k]["pos"]:
                first[k] = r
        bodies = Counter(b for r in records for b in r["touching_bodies"])
        print("   arm bodies touching the keyboard (share of stalled characters): " + (", ".join(
            f"{b} {n / len(records):.0%}" for b, n in bodies.most_common(6)) or "none"))
        joints = Counter(j for r in records for j in r["limit_joints"])
        print("   joints within 2 degrees of a limit (share of stalled characters): " + (", ".join(
            f"{j} {n / len(records):.0%}" for j, n in joints.most_common(7)) or "none"))
        print(f"   highest fingertip during a timed-out character: {np.median(stall_peaks):.0f} mm (median; "
              f"armed again above {1000 * LIFT_OFF_M:.0f} mm)")
        prev = Counter(r["previous"] for r in first.values())
        print("   key before the first stall of a job: " + ", ".join(f"{k} {v}" for k, v in prev.most_common(6)))
    low = np.asarray(after_press)
    print(f"   lowest fingertip in the {AFTER_PRESS_STEPS * 20} ms after a press: {np.median(low):.0f} mm median, "
          f"{np.percentile(low, 10):.0f} mm at the deepest tenth (height above the keys; {len(low)} presses)")
    print(f"stalled_chars={len(records)}/{n_chars} stalled_jobs={len(stalled_jobs)}/{n_jobs}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policies", type=Path, default=None, help="directory with mid-air/ and surface/ policies")
    p.add_argument("--phrases", type=Path, default=SHARED if SHARED.is_file() else BUILTIN_PHRASES)
    p.add_argument("--limit", type=int, default=60)
    p.add_argument("--hands", type=int, default=2)
    p.add_argument("--seed", type=int, default=13)
    p.add_argument("--condition", choices=("mid-air", "surface", "both"), default="both")
    p.add_argument("--layout", type=Path, default=None, help="keyboard (default: the default keyboard, the fingertip one)")
    args = p.parse_args()
    layout = load_layout(args.layout) if args.layout else default_layout()
    phrases, _, _ = read_phrases(args.phrases, layout, lowercase=True, skip_unsupported=True)
    phrases = phrases[:args.limit]
    print(f"{len(phrases)} phrases of {args.phrases.name}, hands={args.hands}, seed {args.seed}")
    for condition in (("mid-air", "surface") if args.condition == "both" else (args.condition,)):
        measure(condition, phrases, args.hands, args.seed, args.policies, layout)


if __name__ == "__main__":
    main()
