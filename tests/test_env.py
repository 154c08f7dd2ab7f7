import re

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from conftest import ROOT
from vkbd.env.core import HALF_EXTENT_SCALE, OBS_SIZE, OBS_SIZES, QVEL_SCALE, TaskConfig
from vkbd.env.curriculum import Curriculum, CurriculumConfig, stage1_curriculum, stage2_curriculum
from vkbd.env.noise import MotorNoise
from vkbd.env.stimuli import CorpusPassages, RandomKeys, load_corpus, normalise_text
from vkbd.env.typing_env import TypingEnv, make_batch
from vkbd.layout import default_layout
from vkbd.model.arm import ArmConfig
from vkbd.model.compile import KEY_THICKNESS_M
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip

QUIET = TaskConfig(noise=MotorNoise(signal_sd=0.0, constant_sd=0.0))


def test_env_checker_passes():
    for stage in (1, 2):
        env = TypingEnv(task=TaskConfig(stage=stage))
        check_env(env, skip_render_check=True)


def test_observation_layout():
    env = TypingEnv(task=QUIET)
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_SIZE,) == env.observation_space.shape and obs.dtype == np.float32
    b = env.batch
    q, qd = b.joint_state(0)
    assert obs[0:7] == pytest.approx(q, abs=1e-6)
    assert obs[7:14] == pytest.approx(qd * QVEL_SCALE, abs=1e-6)
    assert obs[14] == pytest.approx(0.300)  # stage-1 tolerance starts at 300 mm
    assert obs[15:18] == pytest.approx(b.fingertip(0), abs=1e-6)
    key = env.layout.key(info["target"])
    assert obs[18:21] == pytest.approx(env.layout.to_thorax([key.center])[0], abs=1e-6)
    assert obs[21:24] == pytest.approx(obs[18:21] - obs[15:18], abs=1e-6)


def test_noise_bounds_and_clipping():
    rng = np.random.default_rng(0)
    noise = MotorNoise(signal_sd=0.5, constant_sd=0.5)
    a = np.tile(np.array([-1.0, -0.5, 0.0, 0.5, 1.0, 0.9, -0.9]), (4000, 1))
    out = noise.perturb(a, rng)
    assert out.min() >= -1.0 and out.max() <= 1.0
    assert (out == 1.0).any() and (out == -1.0).any()  # clipped, not rescaled
    # zero nominal action: only the constant term acts, with its sd
    assert np.std(out[:, 2]) == pytest.approx(0.5, rel=0.1)
    quiet = MotorNoise(signal_sd=0.0, constant_sd=0.0).perturb(a, rng)
    assert quiet == pytest.approx(a)
    small = MotorNoise(signal_sd=0.1, constant_sd=0.0).perturb(np.full((4000, 1), 0.5), rng)
    assert np.std(small) == pytest.approx(0.05, rel=0.1) and np.mean(small) == pytest.approx(0.5, abs=0.01)


def _place(batch, i, target_xyz):
    """Put the fingertip at a keyboard-frame point by IK (kinematic placement)."""
    lay = batch.layout
    q, err = solve_fingertip(batch.model, batch.index, lay.to_thorax(target_xyz), np.radians(READY_SEED_DEG))
    assert err < 1e-3
    d = batch.datas[i]
    d.qpos[batch.index.joint_qpos] = q
    d.qvel[:] = 0
    mujoco.mj_forward(batch.model, d)


def test_lift_off_rule():
    lay = default_layout()
    b = make_batch(lay, "mid-air", 1, QUIET)
    b.begin_phrase(0)
    g, h = lay.key("g"), lay.key("h")
    _place(b, 0, [g.x, g.y, 0.03])
    assert b.register_contacts(0, 0.0) is None and b.state[0].armed
    _place(b, 0, [g.x, g.y, 0.002])  # fingertip sphere (r = 5 mm) dips 3 mm into 'g'
    hit = b.register_contacts(0, 0.1)
    assert hit is not None and lay.keys[hit.key].label == "g"
    assert np.linalg.norm(hit.xy - np.array(g.center)) < 0.006
    _place(b, 0, [h.x, h.y, 0.002])  # slid over to 'h' without leaving the plane: no second hit
    assert b.register_contacts(0, 0.2) is None
    _place(b, 0, [h.x, h.y, 0.008])  # barely clear of the key (3 mm): not lifted off yet
    assert b.register_contacts(0, 0.25) is None and not b.state[0].armed
    _place(b, 0, [h.x, h.y, 0.002])
    assert b.register_contacts(0, 0.27) is None  # so touching again is no new hit
    _place(b, 0, [h.x, h.y, 0.03])  # lift off...
    assert b.register_contacts(0, 0.3) is None and b.state[0].armed
    _place(b, 0, [h.x, h.y, 0.002])  # ...and press again: counts
    hit = b.register_contacts(0, 0.4)
    assert hit is not None and lay.keys[hit.key].label == "h"


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_soft_versus_rigid_contact(condition):
    """With no control, gravity drops the arm onto the keyboard: it passes through mid-air keys, not a surface."""
    lay = default_layout()
    b = make_batch(lay, condition, 1, QUIET)
    b.begin_phrase(0)
    _place(b, 0, [0.0, 0.0, 0.02])
    d = b.datas[0]
    lowest, max_force = np.inf, 0.0
    for _ in range(1500):  # 3 s
        d.ctrl[:] = 0
        mujoco.mj_step(b.model, d)
        z = lay.to_keyboard(b.fingertip(0))[2]
        lowest = min(lowest, z)
        if d.ncon:
            f = np.zeros(6)
            for c in range(d.ncon):
                mujoco.mj_contactForce(b.model, d, c, f)
                max_force = max(max_force, abs(f[0]))
    if condition == "mid-air":
        assert lowest < -0.05  # fell through the keyboard plane
        assert max_force < 0.05  # N: essentially no contact force
    else:
        assert lowest > -(KEY_THICKNESS_M + 0.004)  # held by the keys / slab
        assert max_force > 1.0


@pytest.mark.parametrize("timeconst, deepest_mm", [(ArmConfig().contact_timeconst_s, (0.5, 2.5)), (0.02, (4.0, 8.0))],
                         ids=["today", "mujoco-default"])
def test_a_tap_on_the_surface_sinks_no_deeper_than_a_fingertip_pulp_gives(timeconst, deepest_mm):
    """A fingertip tapping a rigid key at 1 m/s sinks about 2 mm with today's contact; MuJoCo's default
    contact (what earlier policies were trained with) let it sink twice as far."""
    lay = default_layout()
    b = make_batch(lay, "surface", 1, QUIET, arm=ArmConfig(contact_timeconst_s=timeconst))
    b.begin_phrase(0)
    k = lay.key("g")
    _place(b, 0, [k.x, k.y, 0.0052])
    d, normal = b.datas[0], lay.rotation()[:, 2]
    jac = np.zeros((3, b.model.nv))
    mujoco.mj_jacSite(b.model, d, jac, None, b.index.fingertip_site)
    d.qvel[b.index.joint_qpos] = np.linalg.pinv(jac[:, b.index.joint_qpos]) @ (-1.0 * normal)
    lowest = np.inf
    for _ in range(50):
        d.ctrl[:] = 0
        mujoco.mj_step(b.model, d)
        lowest = min(lowest, lay.to_keyboard(b.fingertip(0))[2] - 0.005)  # the sphere's bottom below the key top
    assert deepest_mm[0] < -1000 * lowest < deepest_mm[1]


def test_curriculum_schedule_on_a_scripted_success_stream():
    cfg = CurriculumConfig(initial_m=0.3, floor_m=0.0125, interval_steps=20_000, window=100, min_episodes=50)
    c = Curriculum(cfg)
    step = 0
    for _ in range(100):
        c.record(True)
    assert not c.update(19_999)  # not before 20,000 steps
    assert c.update(20_000) and c.tolerance == pytest.approx(0.27)
    for _ in range(100):
        c.record(True)
    assert not c.update(39_999) and c.update(40_000) and c.tolerance == pytest.approx(0.243)
    # exactly 90 % is not "more than 90 %"
    for k in range(100):
        c.record(k % 10 != 0)
    assert not c.update(100_000)
    c.record(True)  # window slides: 91 % now
    c.record(True)
    assert c.update(100_000)
    # too few episodes since the last change
    for _ in range(10):
        c.record(True)
    assert not c.update(200_000)
    # floor
    while not c.at_floor:
        step += 20_000
        for _ in range(60):
            c.record(True)
        c.update(step + 200_000)
    assert c.tolerance == pytest.approx(0.0125)
    for _ in range(100):
        c.record(True)
    assert not c.update(10**9)
    # stage 2: shrinks, then snaps to 0 once below the key-centre spacing
    s2 = Curriculum(stage2_curriculum(0.0254).model_copy(update={"min_episodes": 1}))
    tols, step = [], 0
    while s2.tolerance > 0:
        step += 20_000
        s2.record(True)
        assert s2.update(step)
        tols.append(s2.tolerance)
    assert tols[0] == pytest.approx(0.09) and tols[-1] == 0.0 and min(t for t in tols if t > 0) >= 0.0254
    assert stage1_curriculum(0.0125).initial_m == 0.3


def test_curriculum_state_round_trip():
    c = Curriculum(stage1_curriculum(0.0125), tolerance=0.1, last_change=40_000)
    c.record(True)
    c2 = Curriculum(stage1_curriculum(0.0125))
    c2.load_state_dict(c.state_dict())
    assert (c2.tolerance, c2.last_change, list(c2.outcomes)) == (0.1, 40_000, [True])


def _rollout(seed, steps=60):
    env = TypingEnv(task=TaskConfig(stage=2))
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return np.array(out)


def test_determinism_for_a_fixed_seed():
    a, b, c = _rollout(5), _rollout(5), _rollout(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_stimuli():
    lay = default_layout()
    rng = np.random.default_rng(0)
    seqs = [RandomKeys(lay).sample(rng).keys for _ in range(300)]
    assert all(40 <= len(s) <= 80 for s in seqs)
    counts = np.bincount(np.concatenate(seqs), minlength=len(lay.keys))
    assert counts.min() > 0.6 * counts.mean()  # uniform over the keys
    text = load_corpus(None, lay)  # the built-in corpus
    assert set(text) <= lay.chars and len(text) > 2000
    passages = [CorpusPassages(lay, text).sample(rng).keys for _ in range(200)]
    assert all(20 - 2 <= len(p) <= 100 for p in passages)
    assert normalise_text("Hello,  World!\n\tIt's", lay) == "hello world! it's"


def test_vec_env_steps_and_reports_terminal_observations():
    from vkbd.train.vec_env import TypingVecEnv

    b = make_batch(default_layout(), "mid-air", 4, TaskConfig(stage=1))
    v = TypingVecEnv(b)
    obs = v.reset()
    assert obs.shape == (4, OBS_SIZE)
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(200):
        obs, r, d, infos = v.step(rng.uniform(-1, 1, (4, 7)).astype(np.float32))
        for i in np.flatnonzero(d):
            dones += 1
            assert infos[i]["terminal_observation"].shape == (OBS_SIZE,)
            assert "episode_success" in infos[i]
    assert dones > 0 and np.all(np.isfinite(obs))


def documented_noise(motors: str) -> MotorNoise:
    """The motor noise docs/environment.md states for `motors` ("second-order motors", "instant motors")."""
    text = (ROOT / "docs" / "environment.md").read_text(encoding="utf-8")
    m = re.search(rf"- {motors}[^\n]*?σ_s = ([0-9.]+), σ_c = ([0-9.]+),[^\n]*? ([0-9]+) ms", text)
    assert m, f"docs/environment.md states no noise (and interval) for {motors}"
    return MotorNoise(signal_sd=float(m[1]), constant_sd=float(m[2]), interval_s=float(m[3]) / 1000)


def test_registered_with_gymnasium_with_the_documented_noise():
    import gymnasium as gym

    from vkbd.env import ENV_ID

    env = gym.make(ENV_ID, condition="surface")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_SIZE,) and ENV_ID == "vkbd/Typing-v1"
    task, arm = env.unwrapped.task, env.unwrapped.batch.arm
    assert arm.motor.actuator == "second-order" and task.obs_layout == "v2"
    assert task.noise == MotorNoise.for_actuator("second-order") == documented_noise("second-order motors")
    assert MotorNoise.for_actuator("instant") == documented_noise("instant motors")
    env.close()


@pytest.mark.parametrize("stage", [1, 2])
def test_timeout_is_terminal_in_stage_2_and_a_truncation_in_stage_1(stage):
    lay = default_layout()
    task = TaskConfig(stage=stage, episode_s=0.1, noise=MotorNoise(signal_sd=0.0, constant_sd=0.0))
    b = make_batch(lay, "mid-air", 1, task)
    b.curriculum.tolerance = 0.001  # stage 1: unreachable in 0.1 s
    b.begin_phrase(0)
    _place(b, 0, [0.0, 0.0, 0.25])  # far above the keys: no hit within 0.1 s
    out = [b.step(np.zeros((1, 7))) for _ in range(5)]
    r, term, trunc, infos, hits = out[-1]
    assert not hits and infos[0]["episode_steps"] == 5
    if stage == 2:
        assert term[0] and not trunc[0] and r[0] == pytest.approx(task.reward_step + task.reward_wrong)
        assert infos[0]["episode_success"] is False
    else:
        assert trunc[0] and not term[0]


def test_no_hit_on_the_way_back_up_through_a_mid_air_keyboard():
    lay = default_layout()
    b = make_batch(lay, "mid-air", 1, QUIET)
    b.begin_phrase(0)
    g = lay.key("g")
    _place(b, 0, [g.x, g.y, 0.03])
    b.register_contacts(0, 0.0)
    _place(b, 0, [g.x, g.y, 0.002])
    assert b.register_contacts(0, 0.1) is not None  # pressed from the front
    _place(b, 0, [g.x, g.y, -0.03])  # through and below the keyboard: not re-armed
    assert b.register_contacts(0, 0.2) is None and not b.state[0].armed
    _place(b, 0, [g.x, g.y, -0.004])  # coming back up through the key: no hit
    assert b.register_contacts(0, 0.3) is None
    _place(b, 0, [g.x, g.y, 0.03])
    b.register_contacts(0, 0.4)
    assert b.state[0].armed


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_every_phrase_starts_with_the_arm_clear_of_the_keyboard(condition):
    lay = default_layout()
    b = make_batch(lay, condition, 1, TaskConfig(stage=2, reset_noise_deg=15.0), seed=3)  # noisier than default
    starts = []
    for _ in range(300):
        b.reset_arm(0)
        starts.append(b.state[0].armed and not b.keyboard_of(0).keypad.touching(b.datas[0]))
    assert all(starts)  # with 15 deg of noise many raw draws touch the keyboard; those are redrawn


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_a_phrase_starts_with_the_arm_held_still_against_gravity(condition):
    """A held start keeps the fingertip where it is while the motors keep their activation; a start at
    rest falls (in mid-air ~14 cm in 200 ms, through the keyboard plane before a movement can begin)."""
    still = MotorNoise(signal_sd=0.0, constant_sd=0.0)
    drop = {}
    for start in ["hold", "rest"]:
        b = make_batch(default_layout(), condition, 1, TaskConfig(stage=2, noise=still, start_motor=start), seed=4)
        b.reset_arm(0)
        tip = b.fingertip(0).copy()
        held = b.activation[0].copy()
        b.datas[0].ctrl[:] = held
        for _ in range(50):  # 100 ms of physics with the motors as the reset left them
            mujoco.mj_step(b.model, b.datas[0])
        drop[start] = np.linalg.norm(b.fingertip(0) - tip)
        if start == "hold":
            assert np.all(np.abs(held) < 1.0) and np.any(held != 0.0)  # within the motors' range
    assert drop["hold"] < 0.001
    assert drop["rest"] > 0.01


def test_a_policy_without_a_recorded_start_types_from_rest():
    """Policies exported before the held start trained from motors at rest and are simulated so."""
    from types import SimpleNamespace

    from vkbd.simulate.engine import policy_task

    meta = {"task": {"episode_s": 3.0}, "noise": {}, "control_dt_s": 0.02}
    old = SimpleNamespace(metadata=meta, obs_layout="v2", arm=lambda: ArmConfig())
    assert policy_task(old).start_motor == "rest"
    meta["task"]["start_motor"] = "hold"
    assert policy_task(old).start_motor == "hold"


def test_observation_adds_actuator_state_armed_flag_and_target_size():
    env = TypingEnv(task=QUIET)
    obs, info = env.reset(seed=3)
    b = env.batch
    assert obs.shape == (OBS_SIZES["v2"],) == (41,)
    assert np.all(obs[24:38] == 0.0)  # motors at rest after a reset (the default start)
    assert obs[38] == 1.0  # armed: the reset pose is clear of the keyboard
    key = env.layout.key(info["target"])
    w, h = np.ptp(key.outline(), axis=0) / 2
    assert obs[39:41] == pytest.approx(np.array([w, h]) * HALF_EXTENT_SCALE, abs=1e-6)
    obs, *_ = env.step(np.full(7, 0.5, dtype=np.float32))
    assert obs[24:31] == pytest.approx(b.activation[0], abs=1e-6) and np.all(obs[24:31] > 0)
    assert obs[31:38] == pytest.approx(b.excitation[0], abs=1e-6) and np.all(obs[31:38] > obs[24:31])


@pytest.mark.parametrize("actuator", ["instant", "second-order"])
def test_observation_size_for_both_motor_models_and_the_paper_layout(actuator):
    from vkbd.model.actuator import MotorModel
    from vkbd.model.arm import ArmConfig

    arm = ArmConfig(motor=MotorModel(actuator=actuator))
    for layout_name, size in OBS_SIZES.items():
        b = make_batch(default_layout(), "mid-air", 2, QUIET.model_copy(update={"obs_layout": layout_name}), arm=arm)
        for i in range(2):
            b.begin_phrase(i)
        b.step(np.full((2, 7), 0.3))
        assert b.observe_all().shape == (2, size)
        if actuator == "instant":  # the applied control is the activation at once
            assert b.activation[0] == pytest.approx(np.full(7, 0.3))


def test_armed_flag_in_the_observation_across_a_hit_and_a_lift_off():
    lay = default_layout()
    b = make_batch(lay, "mid-air", 1, QUIET)
    b.begin_phrase(0)
    g = lay.key("g")
    _place(b, 0, [g.x, g.y, 0.03])
    b.register_contacts(0, 0.0)
    assert b.observe(0)[38] == 1.0
    _place(b, 0, [g.x, g.y, 0.002])
    assert b.register_contacts(0, 0.1) is not None and b.observe(0)[38] == 0.0
    _place(b, 0, [g.x, g.y, 0.03])
    b.register_contacts(0, 0.2)
    assert b.observe(0)[38] == 1.0


def test_activation_filter_step_response_matches_the_analytic_solution():
    from vkbd.model.actuator import ActivationFilter, MotorModel

    for te, ta in ((0.03, 0.04), (0.04, 0.04)):
        f = ActivationFilter(MotorModel(tau_excitation_s=te, tau_activation_s=ta), 0.002, 10)
        e = a = np.zeros(7)
        seen = []
        for _ in range(20):
            act, e, a = f.trajectory(e, a, np.ones((10, 7)))
            seen.append(act[:, 3])
        t = np.arange(200) * 0.002
        assert np.concatenate(seen) == pytest.approx(f.step_response(t), abs=1e-9)
        assert 0.3 < f.step_response(np.array([0.05]))[0] < 0.5  # half the torque only after ~55-65 ms
        e2, a2 = f.state_after(4, np.zeros(7), np.zeros(7), np.ones((10, 7)))
        assert a2[0] == pytest.approx(f.step_response(0.008), abs=1e-9)


def test_second_order_motors_filter_the_torque_in_the_physics():
    """The motors apply the filter's activation: torque rises from zero, smoothly, never beyond the peak."""
    from vkbd.model import constants as C

    b = make_batch(default_layout(), "mid-air", 1, QUIET)
    b.begin_phrase(0)
    applied = []
    for _ in range(10):
        b.step(np.ones((1, 7)))
        applied.append(b.datas[0].actuator_force.copy() / np.array(C.PEAK_TORQUES))
    applied = np.array(applied)
    assert applied[0].max() < 0.2 and np.all(np.diff(applied[:, 0]) > 0) and applied.max() <= 1.0


def test_motor_noise_is_on_the_excitation_with_its_statistics():
    """Each draw is held for the noise's interval (20 ms: one control period; 40 ms: two), then redrawn
    independently, with the sds of eq. (1)."""
    from vkbd.model.actuator import MotorModel
    from vkbd.model.arm import ArmConfig

    noise = MotorNoise()
    assert (noise.signal_sd, noise.constant_sd, noise.interval_s) == (0.103, 0.185, 0.002)
    noise = MotorNoise(interval_s=0.04)
    b = make_batch(default_layout(), "mid-air", 1, QUIET.model_copy(update={"noise": noise}))
    b.begin_phrase(0)
    filt = b.filter
    draws = []
    for _ in range(600):
        e0, a0 = b.excitation[0].copy(), b.activation[0].copy()
        b.actuate(0, np.full(7, 0.5))
        U = b.period_excitation[0].copy()
        draws.append(U)
        assert b.activation[0] == pytest.approx(filt.state_after(10, e0, a0, U)[1])
    U = np.concatenate(draws)  # one excitation per physics step
    blocks = U.reshape(-1, 20, 7)
    assert np.all(blocks == blocks[:, :1])  # held for 20 physics steps
    held = blocks[:, 0]
    expected_sd = np.sqrt((0.103 * 0.5) ** 2 + 0.185 ** 2)
    assert held.mean() == pytest.approx(0.5, abs=0.02) and held.std() == pytest.approx(expected_sd, rel=0.08)
    assert abs(np.corrcoef(held[:-1, 0], held[1:, 0])[0, 1]) < 0.1  # independent from draw to draw
    every_step = make_batch(default_layout(), "mid-air", 1,
                            QUIET.model_copy(update={"noise": MotorNoise(interval_s=0.002)}))
    every_step.begin_phrase(0)
    every_step.actuate(0, np.full(7, 0.5))
    assert len(np.unique(every_step.period_excitation[0][:, 0])) == 10  # a draw per physics step
    instant = make_batch(default_layout(), "mid-air", 1,
                         QUIET.model_copy(update={"noise": MotorNoise.for_actuator("instant")}),
                         arm=ArmConfig(motor=MotorModel(actuator="instant")))
    instant.begin_phrase(0)
    first, second = instant.actuate(0, np.full(7, 0.5)), instant.actuate(0, np.full(7, 0.5))
    assert np.all(first == first[0]) and np.any(first[0] != second[0])  # the paper: one draw per control period


def test_a_hit_starts_the_next_movement_with_a_fresh_noise_draw():
    b = make_batch(default_layout(), "mid-air", 1, QUIET.model_copy(update={"noise": MotorNoise(interval_s=0.04)}))
    b.begin_phrase(0)
    b.actuate(0, np.full(7, 0.5))
    assert b.noise.left[0] == 10  # half of the 40 ms draw still to hold
    b.settle(0, 3)
    assert b.noise.left[0] == 0


def test_policies_without_a_noise_interval_keep_the_one_they_were_trained_with():
    assert MotorNoise.recorded({"signal_sd": 0.103, "constant_sd": 0.185}, "second-order", 0.02).interval_s == 0.002
    assert MotorNoise.recorded({"signal_sd": 0.1, "constant_sd": 0.02}, "instant", 0.02).interval_s == 0.02
    assert MotorNoise.recorded({"signal_sd": 0.1, "constant_sd": 0.02, "interval_s": 0.04}, "instant", 0.02).interval_s == 0.04


def test_keyboard_geometry_is_drawn_per_phrase():
    task = QUIET.model_copy(update={"stage": 2, "keyboard_scales": ((0.6, 0.36), (0.6, 0.6), (1.4, 0.84), (1.4, 1.4))})
    b = make_batch(default_layout(), "mid-air", 1, task, seed=0)
    assert len(b.keyboards) == 4
    seen = set()
    for _ in range(40):
        b.begin_phrase(0)
        kb = b.keyboard_of(0)
        seen.add((kb.pitch_scale, kb.size_scale))
        obs = b.observe(0)
        t = b.target(0)
        assert obs[18:21] == pytest.approx(kb.key_pos[t], abs=1e-6)
        assert obs[39:41] == pytest.approx(kb.half_extents[t] * HALF_EXTENT_SCALE, abs=1e-6)
        assert obs[14] == pytest.approx(b.curriculum.tolerance * kb.pitch_scale)
    assert len(seen) == 4
    base, big = default_layout(), b.keyboards[-1].layout
    assert big.min_center_distance() == pytest.approx(1.4 * base.min_center_distance())


def test_gymnasium_env_returns_the_terminal_observation_and_works_under_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = TypingEnv(task=TaskConfig(stage=2, episode_s=0.1, noise=MotorNoise(signal_sd=0.0, constant_sd=0.0)))
    obs, info = env.reset(seed=1)
    _place(env.batch, 0, [0.0, 0.0, 0.25])
    first_target = info["target"]
    for _ in range(5):
        obs, r, term, trunc, info = env.step(np.zeros(7, dtype=np.float32))
    assert term and info["char_pos"] == 0
    assert obs == pytest.approx(info["terminal_observation"])
    key = env.layout.key(first_target)
    assert obs[18:21] == pytest.approx(env.layout.to_thorax([key.center])[0], abs=1e-6)  # still the old target
    obs2, _ = env.reset()
    assert env.batch.state[0].pos == 1 and np.all(np.isfinite(obs2))
    venv = DummyVecEnv([lambda: TypingEnv(task=TaskConfig(stage=2, episode_s=0.1))])
    venv.reset()
    for _ in range(12):
        o, r, d, infos = venv.step(np.zeros((1, 7), dtype=np.float32))
        if d[0]:
            assert infos[0]["terminal_observation"].shape == (41,)


def test_a_sensory_delay_shows_the_policy_its_arm_as_it_was():
    """Joint state `proprioception` late, fingertip `vision` late (whole control steps); the motors' state
    and the target are current; until the delay has passed, the arm as it started."""
    env = TypingEnv(task=TaskConfig(stage=2, sensory_delay_s=(0.04, 0.1)))
    obs, _ = env.reset(seed=3)
    b = env.batch
    assert b.delay_steps == (2, 5)
    q0, tip0 = b.joint_state(0)[0].copy(), b.fingertip(0).copy()
    qs, tips = [q0], [tip0]
    for t in range(1, 9):
        obs, _, term, trunc, _ = env.step(np.full(7, 0.3, dtype=np.float32))
        assert not (term or trunc)
        qs.append(b.joint_state(0)[0].copy())
        tips.append(b.fingertip(0).copy())
        assert obs[0:7] == pytest.approx(qs[max(0, t - 2)], abs=1e-6)
        assert obs[15:18] == pytest.approx(tips[max(0, t - 5)], abs=1e-6)
        assert obs[18:21] - obs[15:18] == pytest.approx(obs[21:24], abs=1e-6)  # target minus the sensed tip
        assert obs[24:31] == pytest.approx(b.activation[0], abs=1e-6)
    assert not np.allclose(qs[-1], qs[-3])  # the arm moved: the delay is visible
    with pytest.raises(ValueError, match=">= 0"):
        TaskConfig(sensory_delay_s=(-0.01, 0.1))


def test_efference_copies_show_the_policy_its_last_commands_oldest_first():
    """The observation ends with the commands of the last N control steps, clipped to the motors' range
    and before the noise; a new phrase forgets them."""
    from vkbd.env.core import OBS_SIZES, obs_size

    task = TaskConfig(stage=2, sensory_delay_s=(0.06, 0.1), efference_steps=3)
    env = TypingEnv(task=task)
    assert obs_size(task) == OBS_SIZES["v2"] + 21 and env.observation_space.shape == (62,)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (62,) and not obs[41:].any()
    sent = [np.linspace(-1, 1, 7) * k for k in (0.2, 0.5, 2.0)]  # the last one beyond the motors' range
    for a in sent:
        obs, *_ = env.step(a.astype(np.float32))
    assert obs[41:].reshape(3, 7) == pytest.approx(np.stack([sent[0], sent[1], np.clip(sent[2], -1, 1)]), abs=1e-6)
    obs, *_ = env.step(np.zeros(7, dtype=np.float32))
    assert obs[41:48] == pytest.approx(sent[1], abs=1e-6) and not obs[55:].any()  # shifted by one
    obs, _ = env.reset(seed=4)
    assert not obs[41:].any()
    assert obs_size(TaskConfig()) == 41  # none by default: every earlier policy's observation


@pytest.mark.parametrize("stage", [1, 2])
def test_the_effort_cost_pays_the_squared_commands_and_changes_nothing_else(stage):
    quiet = MotorNoise(signal_sd=0.0, constant_sd=0.0)
    action = np.array([[0.5, -1.0, 0.0, 0.2, 3.0, 0.0, -0.1]])  # 3.0 is clipped to 1.0
    out = {}
    for weight in (0.0, 1e-2):
        b = make_batch(default_layout(), "mid-air", 1, TaskConfig(stage=stage, noise=quiet, effort_weight=weight))
        b.begin_phrase(0)
        _place(b, 0, [0.0, 0.0, 0.25])
        out[weight] = b.step(action)
    (r0, *_, i0, _), (r1, *_, i1, _) = out[0.0], out[1e-2]
    assert "reward_effort" not in i0[0]
    assert i1[0]["reward_effort"] == pytest.approx(-1e-2 * (0.25 + 1 + 0.04 + 1 + 0.01))
    assert r1[0] == pytest.approx(r0[0] + i1[0]["reward_effort"])


def test_held_noise_whole_draws_are_the_general_plan():
    """A period of whole draws (the hold divides the period, none left over) takes the short path; it
    draws what the general plan draws and gives every step the same pair, period after period."""
    from vkbd.env.noise import HeldNoise

    for hold in (1, 2, 5, 10):
        quick, general = HeldNoise(1, 7, hold), HeldNoise(1, 7, hold)
        r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
        for _ in range(5):
            got = quick.period(0, r1, 10)
            which, n_new, left = general._plan(int(general.left[0]), 10)
            draws = np.concatenate([general.z[0][:, None], r2.standard_normal((2, n_new, 7))], axis=1)
            general.z[0], general.left[0] = draws[:, n_new], left
            assert np.array_equal(got, draws[:, which]) and np.array_equal(quick.z, general.z)
            assert quick.left[0] == general.left[0] == 0


def test_job_generators_are_numpy_default_rng():
    from vkbd.env.core import _generator

    for seed in [(13, 5, 0, 1), (13, 5, 0, 1, 7), (0,)]:
        a, b = np.random.default_rng(seed), _generator(seed)
        assert np.array_equal(a.standard_normal(50), b.standard_normal(50)) and a.integers(10**9) == b.integers(10**9)


def test_observations_read_the_live_physics_after_a_keyboard_change():
    """The batch keeps views into each arm's MjData; an arm that moves to another keyboard geometry gets a
    new MjData, and its observation must follow it."""
    task = TaskConfig(stage=2, keyboard_scales=((1.0, 1.0), (0.8, 0.8), (1.2, 1.0)))
    b = make_batch(default_layout(), "mid-air", 4, task, seed=1)
    for _ in range(6):
        for i in range(b.n):
            b.begin_phrase(i)
        b.step(np.zeros((b.n, 7)))
        obs = b.observe_all()
        for i in range(b.n):
            d = b.datas[i]
            assert np.array_equal(obs[i, :7], d.qpos[b.index.joint_qpos].astype(np.float32))
            assert np.array_equal(obs[i, 15:18], d.site_xpos[b.index.fingertip_site].astype(np.float32))
            kb = b.keyboard_of(i)
            assert np.array_equal(obs[i, 18:21], kb.key_pos[b.target(i)].astype(np.float32))
            assert obs[i, 14] == np.float32(b.tolerance(i))
