"""The pointing lab: two round targets of width W at distance D, in four directions, tapped in turn."""

import numpy as np
import pytest

from vkbd.env.core import TaskConfig
from vkbd.env.noise import MotorNoise
from vkbd.env.pointing import DIRECTIONS_DEG, DISTANCES_M, WIDTHS_M, Alternating, lab_keyboards, two_targets
from vkbd.env.typing_env import make_pointing_batch
from vkbd.layout import default_layout
from vkbd.layout.schema import PressRule


def test_two_targets_lie_on_the_base_plane_at_the_distance_asked():
    base = default_layout().model_copy(update={"press": PressRule(bodies="fingertip", zone="cell")})
    lay = two_targets(base, 0.015, 0.15, 45.0)
    a, b = np.array(lay.key("a").center), np.array(lay.key("b").center)
    assert np.linalg.norm(b - a) == pytest.approx(0.15) and (b - a)[0] == pytest.approx((b - a)[1])
    assert lay.key("a").radius_m == pytest.approx(0.0075)
    assert lay.pose == base.pose and lay.press == base.press.model_copy(update={"zone": "key"})
    assert [k.label for k in lay.keys] == ["a", "b", "space"]


def test_the_lab_spans_every_width_distance_and_direction_with_relative_scales():
    reference, variants = lab_keyboards(default_layout())
    assert len(variants) == len(WIDTHS_M) * len(DISTANCES_M) * len(DIRECTIONS_DEG)
    for lay, size, pitch in variants:
        w = 2 * lay.key("a").radius_m
        d = np.linalg.norm(np.subtract(lay.key("b").center, lay.key("a").center))
        assert size == pytest.approx(w / (2 * reference.key("a").radius_m))
        assert pitch == pytest.approx(d / np.linalg.norm(np.subtract(reference.key("b").center, reference.key("a").center)))


def test_taps_alternate():
    rng = np.random.default_rng(0)
    for _ in range(20):
        keys = Alternating().sample(rng).keys
        assert 20 <= len(keys) <= 40 and np.all(keys[1:] != keys[:-1]) and set(keys) <= {0, 1}


def test_a_pointing_batch_draws_lab_keyboards_and_steps():
    task = TaskConfig(stage=2, noise=MotorNoise(signal_sd=0.0, constant_sd=0.0))
    b = make_pointing_batch(default_layout(), "mid-air", 4, task, seed=1)
    assert len(b.keyboards) == 48
    drawn = set()
    for _ in range(10):
        for i in range(b.n):
            b.begin_phrase(i)
            drawn.add(b.state[i].keyboard)
    assert len(drawn) > 10  # a keyboard per sequence
    for _ in range(5):
        r, term, trunc, infos, hits = b.step(np.zeros((4, 7)))
    assert b.observe_all().shape == (4, 41)


def test_a_press_beside_the_target_is_a_miss_in_the_lab_and_nothing_on_a_keyboard():
    import mujoco

    from vkbd.model.ik import READY_SEED_DEG, solve_fingertip

    for count_misses in (True, False):
        task = TaskConfig(stage=2, noise=MotorNoise(signal_sd=0.0, constant_sd=0.0), count_misses=count_misses)
        vr = default_layout().model_copy(update={"press": PressRule(bodies="fingertip")})
        b = make_pointing_batch(vr, "mid-air", 1, task, seed=1)
        b.begin_phrase(0)
        lay = b.keyboard_of(0).layout
        assert lay.press.zone == "key"
        a = lay.keys[b.target(0)]
        for dz in (0.03, 0.003):  # armed above, then a press 4 mm beside the target's edge
            xyz = [a.x + a.radius_m + 0.004, a.y, dz]
            q, err = solve_fingertip(b.model, b.index, lay.to_thorax(xyz), np.radians(READY_SEED_DEG))
            d = b.datas[0]
            d.qpos[b.index.joint_qpos] = q
            mujoco.mj_forward(b.keyboard_of(0).model, d)
            hit = b.register_contacts(0, 0.0)
        if count_misses:  # an error once the tolerance is 0; correct while it still reaches the point
            assert hit is not None and hit.key == -1 and hit.correct == (b.tolerance(0) > a.radius_m + 0.004)
        else:
            assert hit is None
        assert not b.state[0].armed


def test_the_lab_curriculum_shrinks_from_100_mm_to_the_targets():
    from vkbd.env.pointing import lab_curriculum

    reference, _ = lab_keyboards(default_layout())
    c = lab_curriculum(reference, 2)
    assert c.tolerance == 0.1 and c.config.snap_to_zero_below_m == reference.key("a").radius_m
