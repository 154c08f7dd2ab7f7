"""Key presses as the keyboard declares them (vkbd.env.press): fingertip or any arm body, crossing or
lowest point, drawn key or cell; and where a phrase may start (resets)."""

import mujoco
import numpy as np
import pytest

from vkbd.env.core import TaskConfig
from vkbd.env.noise import MotorNoise
from vkbd.env.typing_env import make_batch
from vkbd.errors import VkbdError
from vkbd.layout import default_layout
from vkbd.layout.io import parse_layout
from vkbd.layout.schema import PressRule
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip

QUIET = TaskConfig(stage=2, noise=MotorNoise(signal_sd=0.0, constant_sd=0.0))
PAPER = PressRule(bodies="arm", zone="key")
VR = PressRule(bodies="fingertip")


def _batch(rule: PressRule | None = None, condition="mid-air", task=QUIET):
    lay = default_layout()
    if rule is not None:
        lay = lay.model_copy(update={"press": rule})
    b = make_batch(lay, condition, 1, task, seed=0)
    b.begin_phrase(0)
    return b, lay


def _place(b, xyz):
    q, err = solve_fingertip(b.model, b.index, b.layout.to_thorax(xyz), np.radians(READY_SEED_DEG))
    assert err < 1e-3
    d = b.datas[0]
    d.qpos[b.index.joint_qpos] = q
    d.qvel[:] = 0
    mujoco.mj_forward(b.model, d)
    return b.register_contacts(0, 0.0)


def _gap_between(lay, a, b):
    """A point on the line between two neighbouring keys' centres, in the gap between their outlines."""
    ka, kb = lay.key(a), lay.key(b)
    return 0.5 * (np.array(ka.center) + np.array(kb.center))


def test_the_default_keyboard_presses_as_a_vr_keyboard_and_the_papers_rule_is_one_field_away():
    from conftest import ROOT

    from vkbd.layout import load_layout

    assert default_layout().press == VR == PressRule(bodies="fingertip", point="crossing", zone="cell")
    assert PressRule().bodies == "arm"  # a layout without "press" keeps the paper's rule it was written for
    paper = load_layout(ROOT / "layouts" / "dudley2019-hex.json")
    assert paper.press.bodies == "arm" and paper.keys == default_layout().keys


@pytest.mark.parametrize("rule", [VR, PAPER], ids=["fingertip", "paper"])
def test_a_press_needs_a_lift_off_before_the_next(rule):
    b, lay = _batch(rule)
    g, h = lay.key("g"), lay.key("h")
    assert _place(b, [g.x, g.y, 0.03]) is None and b.state[0].armed
    hit = _place(b, [g.x, g.y, 0.002])
    assert hit is not None and lay.keys[hit.key].label == "g"
    assert _place(b, [h.x, h.y, 0.002]) is None  # slid over without lifting: no second press
    assert _place(b, [h.x, h.y, 0.008]) is None and not b.state[0].armed  # 3 mm up: not lifted off yet
    assert _place(b, [h.x, h.y, 0.03]) is None and b.state[0].armed
    hit = _place(b, [h.x, h.y, 0.002])
    assert hit is not None and lay.keys[hit.key].label == "h"


def test_a_fingertip_press_lands_where_the_fingertip_crosses_the_plane():
    b, lay = _batch(VR)
    g = lay.key("g")
    _place(b, [g.x, g.y, 0.03])
    hit = _place(b, [g.x + 0.004, g.y - 0.003, 0.004])
    assert hit is not None and hit.xy == pytest.approx([g.x + 0.004, g.y - 0.003], abs=1e-3)


def test_a_press_in_the_gap_belongs_to_the_nearest_cell_but_to_no_drawn_key():
    lay = default_layout()
    gap = _gap_between(lay, "g", "h")
    assert lay.nearest_key(gap)[1] > 0  # outside both drawn outlines
    assert 0 < lay.cell_margin() < lay.min_center_distance() / 2
    point = gap + np.array([-0.0005, 0.0])  # a little nearer 'g'
    b, _ = _batch(VR)
    _place(b, [*point, 0.03])
    hit = _place(b, [*point, 0.004])
    assert hit is not None and lay.keys[hit.key].label == "g"
    b, _ = _batch(PressRule(bodies="fingertip", zone="key"))
    _place(b, [*point, 0.03])
    assert _place(b, [*point, 0.004]) is None and not b.state[0].armed  # types nothing, yet needs a lift-off


@pytest.mark.parametrize("rule, grows", [(VR, True), (PAPER, False), (PressRule(bodies="fingertip", zone="key"), False)])
def test_the_policy_is_shown_the_zone_a_press_lands_in_when_asked(rule, grows):
    from vkbd.env.core import HALF_EXTENT_SCALE

    drawn, _ = _batch(rule)
    zone, lay = _batch(rule, task=QUIET.model_copy(update={"target_size": "zone"}))
    half = slice(-2, None)  # v2: the target's half-extents close the observation
    margin = lay.cell_margin() if grows else 0.0
    assert grows == (margin > 0)
    np.testing.assert_allclose(zone.observe(0)[half], drawn.observe(0)[half] + margin * HALF_EXTENT_SCALE, rtol=1e-6)


def test_the_target_size_shown_is_recorded_only_when_it_is_the_zone_and_simulation_reads_it():
    from vkbd.simulate.engine import policy_task
    from vkbd.train.config import TrainConfig
    from vkbd.train.metadata import policy_metadata

    def record(cfg):
        return policy_metadata(config={}, condition="mid-air", layout_name="x", press={}, arm=cfg.arm,
                               task=cfg.task(2), hidden=[8], stages={}, wall_s=0.0, seed=0, ent_coef=0.1)

    zone = TrainConfig(target_size="zone")
    assert "target_size" not in record(TrainConfig())["task"]  # every earlier policy was shown the drawn key
    assert zone.task(1).target_size == zone.task(2).target_size == "zone"

    class Recorded:
        metadata, obs_layout = record(zone), "v2"

        @staticmethod
        def arm():
            return zone.arm

    assert policy_task(Recorded).target_size == "zone"


def test_a_lowest_point_press_waits_for_the_fingertip_to_turn():
    b, lay = _batch(PressRule(bodies="fingertip", point="lowest"))
    g = lay.key("g")
    _place(b, [g.x, g.y, 0.03])
    assert _place(b, [g.x, g.y, 0.004]) is None  # reached the plane, still going down
    assert _place(b, [g.x + 0.003, g.y, -0.01]) is None  # deeper (mid-air: through the key)
    hit = _place(b, [g.x + 0.006, g.y, -0.005])  # on the way back
    assert hit is not None and hit.xy == pytest.approx([g.x + 0.003, g.y], abs=1e-3)


def _posture_with_the_hand_on_a_key_and_the_fingertip_clear(b):
    """Search postures until an arm body other than the fingertip touches a key while the fingertip is
    clear above the keys."""
    rng = np.random.default_rng(1)
    d, kp = b.datas[0], b.keyboard_of(0).keypad
    fingertip = mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_GEOM, "fingertip")
    lo, hi = b.index.joint_range.T
    for _ in range(5000):
        d.qpos[b.index.joint_qpos] = rng.uniform(lo, hi)
        d.qvel[:] = 0
        mujoco.mj_forward(b.model, d)
        geoms = d.contact.geom[:d.ncon]
        on_key = [g for g in geoms if (b.index.geom_key[g] >= 0).any() and fingertip not in g]
        if on_key and kp.fingertip_clear(d):
            return
    pytest.fail("no such posture found")


def test_only_the_fingertip_presses_on_a_fingertip_keyboard():
    """The hand or forearm on a key while the fingertip is above the keys: the paper's rule registers a
    press, a fingertip keyboard does not."""
    for rule, presses in ((VR, False), (PressRule(), True)):  # the paper's rule: a layout without "press"
        b, _ = _batch(rule)
        _posture_with_the_hand_on_a_key_and_the_fingertip_clear(b)
        b.state[0].armed = True
        assert (b.register_contacts(0, 0.0) is not None) == presses


def test_layout_press_rule_is_validated_with_a_message():
    lay = default_layout().model_dump(mode="json")
    lay["press"] = {"bodies": "wrist"}
    with pytest.raises(VkbdError) as info:
        parse_layout(lay, "bad.json")
    assert "press.bodies" in str(info.value) and "fingertip" in str(info.value)


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_spread_resets_start_anywhere_on_the_users_side_never_in_contact(condition):
    task = QUIET.model_copy(update={"reset_spread": 1.0})
    b, lay = _batch(condition=condition, task=task)
    postures = []
    for _ in range(60):
        b.reset_arm(0)
        d = b.datas[0]
        assert b.state[0].armed and not b.keyboard_of(0).keypad.touching(d)
        postures.append(d.qpos[b.index.joint_qpos].copy())
    spread = np.ptp(np.array(postures), axis=0)
    lo, hi = b.index.joint_range.T
    assert np.all(spread > 0.5 * (hi - lo))  # far beyond the ready pose's few degrees
    assert np.abs(b.activation[0]).max() > 0.1  # the motors start somewhere in their range too


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_the_fast_path_types_exactly_what_the_full_press_check_does(condition, monkeypatch):
    """(On a fingertip keyboard: the paper's rule has its own fast path, `ncon == 0` while armed.)"""
    """Skipping the press logic in physics steps where nothing can change must not change a trace."""
    from vkbd.env.press import Keypad
    from vkbd.paths import shipped_policy_dir
    from vkbd.policy.io import load_policy
    from vkbd.simulate.engine import job_seed, run_batches
    from vkbd.simulate.hands import LEFT, RIGHT

    lay = default_layout().model_copy(update={"press": VR})
    policy = load_policy(shipped_policy_dir(condition), condition)
    jobs = {RIGHT: [np.array([lay.labels.index(c) for c in "hello"])], LEFT: []}

    def episodes():
        out = run_batches(lay, policy, jobs, {RIGHT: [job_seed(4, 0, 0, RIGHT)], LEFT: []})[RIGHT]
        return [[(e.key, e.xy, e.duration_s) for e in job] for job in out]

    fast = episodes()
    assert sum(e[0] >= 0 for job in fast for e in job) >= 3  # it pressed keys
    monkeypatch.setattr(Keypad, "idle_band", lambda self, s: (np.inf, -np.inf))
    assert episodes() == fast


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_the_fingertip_height_sensor_is_the_fingertip_above_the_key_plane(condition):
    """The fast path reads MuJoCo's keyboard-frame sensor; the press check computes the same height from
    the site position the step left in the data."""
    import mujoco

    from vkbd.env.press import HEIGHT_SLACK_M, Keypad
    from vkbd.model.compile import SceneIndex, compile_model

    lay = default_layout()
    model = compile_model(lay, condition)
    index = SceneIndex.of(model, lay)
    keypad, d = Keypad(lay, index), mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for _ in range(500):
        d.ctrl[:] = rng.uniform(-0.5, 0.5, model.nu)
        mujoco.mj_step(model, d)
        height = float((d.site_xpos[index.fingertip_site] - keypad.origin) @ keypad.normal)
        assert abs(d.sensordata[index.fingertip_height] - height) < HEIGHT_SLACK_M / 1000


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_the_shipped_policies_type_the_recorded_touches_for_the_same_seed(condition, tmp_path, capsys, monkeypatch):
    """Same seed, same traces: the shipped policies on the default keyboard type the touches recorded in
    tests/data (two phrases, seed 5; regenerate them only for a change meant to alter traces, such as
    the per-keystroke random streams), on the MuJoCo release pinned in constraints.txt. The same keys, in
    the same order, by the same hands; times and positions to rounding: torch and numpy pick their SIMD
    kernels by CPU (AVX-512 or AVX2), so the last digits, and from there a fraction of a millimetre,
    differ between machines (one machine repeats itself to the digit)."""
    import csv
    from pathlib import Path

    from conftest import ROOT, run_cli_in_process

    phrases = tmp_path / "phrases.txt"
    phrases.write_text("the quick brown fox\njumps over a lazy dog\n")
    out = tmp_path / "t.csv"
    proc = run_cli_in_process(capsys, monkeypatch, "simulate", ROOT / "layouts" / "dudley2019-hex-fingertip.json", phrases,
                              "--condition", condition, "--seed", "5", "--workers", "1", "-o", out)
    assert proc.returncode == 0, proc.stderr
    golden = list(csv.DictReader(open(Path(__file__).parent / "data" / f"shipped-{condition}-seed5.csv")))
    now = list(csv.DictReader(open(out)))
    assert len(now) == len(golden)
    for g, n in zip(golden, now):
        assert [n[k] for k in ("phrase_id", "touch_index", "key", "intended", "hand")] == \
            [g[k] for k in ("phrase_id", "touch_index", "key", "intended", "hand")]
        assert abs(float(n["t_ms"]) - float(g["t_ms"])) <= 5.0  # measured across two CPUs: <= 1.7 ms
        assert np.hypot(float(n["x_m"]) - float(g["x_m"]), float(n["y_m"]) - float(g["y_m"])) <= 1e-3  # <= 0.3 mm


def _scripted(b, monkeypatch, points):
    """Each control step puts the fingertip at the next point (keyboard frame) and reads the press there."""
    path = iter(points)
    monkeypatch.setattr(b, "_physics", lambda i, dt: (_place(b, next(path)), False))


def _phrase(b, lay, labels):
    b.state[0].sequence = np.array([[k.label for k in lay.keys].index(c) for c in labels])
    b.state[0].pos, b.state[0].steps = 0, 0


@pytest.mark.parametrize("end", ["press", "release", "phrase"])
def test_a_keystroke_episode_ends_at_the_press_or_at_its_release(end, monkeypatch):
    task = QUIET.model_copy(update={"episode_end": end})
    b, lay = _batch(VR, task=task)
    _phrase(b, lay, "ghj")
    g, h = lay.key("g"), lay.key("h")
    _scripted(b, monkeypatch, [[g.x, g.y, 0.03], [g.x, g.y, 0.002], [h.x, h.y, -0.02], [h.x, h.y, 0.008],
                               [h.x, h.y, 0.03]])
    step = lambda: b.step(np.zeros((1, 7)))  # noqa: E731
    r, term, _, _, _ = step()
    assert r[0] == pytest.approx(-0.1) and not term[0]
    r, term, _, info, hits = step()  # the press on g: paid, and h is the target from here on
    assert len(hits) == 1 and hits[0].correct and r[0] == pytest.approx(9.9)
    assert lay.keys[b.target(0)].label == "h"
    if end == "press":
        assert term[0] and info[0]["episode_success"]
        return
    if end == "phrase":  # the press is not terminal: the next character follows in the same episode
        assert not term[0] and info[0]["episode_success"] and b.state[0].steps == 0
        return
    assert not term[0]
    for _ in range(2):  # behind the plane, then 3 mm above it: not released yet, each step costs time
        r, term, _, _, _ = step()
        assert r[0] == pytest.approx(-0.1) and not term[0] and not b.state[0].armed
    r, term, _, info, _ = step()  # clear of the keys: released, the episode of the press on g ends
    assert term[0] and r[0] == pytest.approx(-0.1) and info[0]["episode_success"]
    assert b.state[0].armed and lay.keys[b.target(0)].label == "h" and b.state[0].steps == 0


def test_a_hand_that_does_not_release_within_the_time_limit_fails_its_keystroke(monkeypatch):
    b, lay = _batch(VR, task=QUIET.model_copy(update={"episode_end": "release"}))
    _phrase(b, lay, "gh")
    g = lay.key("g")
    n = b.max_steps
    _scripted(b, monkeypatch, [[g.x, g.y, 0.002]] + [[g.x, g.y, -0.02]] * n)
    results = [b.step(np.zeros((1, 7))) for _ in range(n)]
    assert not any(t[0] for _, t, _, _, _ in results[:-1])
    r, term, trunc, info, _ = results[-1]
    assert term[0] and not trunc[0] and r[0] == pytest.approx(-1.1) and not info[0]["episode_success"]


def test_a_phrase_episode_ends_at_its_last_press(monkeypatch):
    b, lay = _batch(VR, task=QUIET.model_copy(update={"episode_end": "phrase"}))
    _phrase(b, lay, "gh")
    g, h = lay.key("g"), lay.key("h")
    _scripted(b, monkeypatch, [[g.x, g.y, 0.002], [h.x, h.y, 0.03], [h.x, h.y, 0.002]])
    ends = [bool(b.step(np.zeros((1, 7)))[1][0]) for _ in range(3)]
    assert ends == [False, False, True]


def test_each_character_of_a_seeded_job_draws_from_its_own_seed(monkeypatch):
    """Common random numbers per keystroke: however many control steps (and noise draws) the first
    character took, the second meets the same generator, so keyboards compared on the same seeds stay
    paired after their first difference in timing."""
    def second_character_draws(approach_steps):
        b, lay = _batch(VR, task=QUIET.model_copy(update={"episode_end": "phrase"}))
        _phrase(b, lay, "gh")
        b.state[0].seed = (7, 3, 0, 0)  # a simulated job's seed (vkbd.simulate.engine.job_seed)
        b.rngs[0] = np.random.default_rng(b.state[0].seed)
        g = lay.key("g")
        path = iter([[g.x, g.y, 0.03]] * approach_steps + [[g.x, g.y, 0.002]])

        def physics(i, dt):  # the step drew this period's motor noise before it
            return _place(b, next(path)), False

        monkeypatch.setattr(b, "_physics", physics)
        for _ in range(approach_steps + 1):
            b.step(np.zeros((1, 7)))
        assert lay.keys[b.target(0)].label == "h"
        return b.rngs[0].standard_normal(4)

    first = second_character_draws(1)
    assert np.array_equal(first, second_character_draws(6))
    assert np.array_equal(first, np.random.default_rng((7, 3, 0, 0, 1)).standard_normal(4))


def test_one_point_nearest_key_is_the_batched_one():
    from conftest import ROOT
    from vkbd.layout.io import load_layout

    lay = load_layout(ROOT / "layouts" / "dudley2019-hex-fingertip.json")
    pts = np.random.default_rng(0).uniform(-0.15, 0.15, (2000, 2))
    keys, dists = lay.nearest_key(pts)
    for p, k, dist in zip(pts, keys, dists):
        k1, d1 = lay.nearest_key(p)
        assert k1 == k and d1 == dist
