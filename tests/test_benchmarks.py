"""The benchmarks' own measurements: what they count is what happened in the simulation."""

import sys
from collections import defaultdict
from pathlib import Path

import pytest

from vkbd.env.core import TypingBatch
from vkbd.env.press import Keypad
from vkbd.layout import default_layout

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import keystroke_phases  # noqa: E402

PHRASES = ["the quick brown fox", "my watch fell in the water", "time to go shopping"]


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_keystroke_phases_splits_every_keystroke_of_a_fingertip_keyboard(condition, monkeypatch):
    """The fast path checks a disarmed fingertip only at its 5 mm lift-off; the phases must still see it
    leave the key plane, for every keystroke, and the parts must add up to the keystroke."""
    # `instrument` patches the two classes for the process: monkeypatch puts the originals back
    monkeypatch.setattr(TypingBatch, "register_contacts", TypingBatch.register_contacts)
    monkeypatch.setattr(Keypad, "idle_band", Keypad.idle_band)
    assert default_layout().press.bodies == "fingertip"
    events = defaultdict(dict)
    keystroke_phases.instrument(events)
    r = keystroke_phases.measure(condition, PHRASES, 1, 0, events)
    typed = sum(map(len, PHRASES))
    assert r["n"] >= 0.8 * (typed - len(PHRASES))  # each hit after a phrase's first, bar misses
    contact, lift, approach, total = (r[k][0] for k in ("contact", "lift-off", "approach", "keystroke"))
    assert contact > 0 and lift > 0 and approach > 0
    assert contact + lift + approach == pytest.approx(total)
