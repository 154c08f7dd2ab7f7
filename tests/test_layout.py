import copy
import json

import mujoco
import numpy as np
import pytest

from conftest import LAYOUTS, ROOT, assert_user_error, invoke, run_cli
from vkbd.errors import VkbdError
from vkbd.layout import default_layout, load_layout, mirror_layout, parse_layout
from vkbd.layout.schema import mirror_keyboard_xy
from vkbd.model import constants as C
from vkbd.model.compile import KEY_THICKNESS_M, SceneIndex, build_spec, compile_model
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip


def small_layout(**over):
    data = {
        "name": "tiny",
        "pose": {"position_m": [0.4, 0.0, -0.2], "tilt_deg": 20},
        "keys": [
            {"label": "a", "x": -0.03, "y": 0.0, "shape": "hexagon", "size_m": 0.025},
            {"label": "b", "x": 0.0, "y": 0.0, "shape": "circle", "size_m": 0.02},
            {"label": "space", "x": 0.0, "y": -0.04, "shape": "rectangle", "size_m": [0.1, 0.02]},
        ],
    }
    data.update(over)
    return data


def test_shipped_layouts_validate():
    names = {p.stem for p in LAYOUTS}
    assert {"dudley2019-hex", "qwerty-rect19", "compact-hex20"} <= names
    for path in LAYOUTS:
        lay = load_layout(path)
        assert "space" in lay.labels and len(lay.keys) >= 30


def test_default_layout_is_the_study_keyboard():
    lay = default_layout()
    assert lay.pose.position_m == (0.40, 0.0, -0.20) and lay.pose.tilt_deg == 20
    assert set("qwertyuiopasdfghjklzxcvbnm'?!.") <= set(lay.labels)
    assert "," not in lay.labels
    top = [lay.key(c) for c in "qwertyuiop"]
    outline = np.concatenate([k.outline() for k in top])
    assert 0.24 <= outline[:, 0].max() - outline[:, 0].min() <= 0.26  # top row ~250 mm wide
    assert all(k.shape == "hexagon" and k.size_m == 0.025 for k in top)
    assert lay.key("space").size_m[0] > 4 * 0.025  # wide space bar


def test_rows_expand_to_the_same_keys_as_explicit_keys():
    rows = {"name": "r", "pose": {"position_m": [0.4, 0, -0.2]},
            "rows": {"pitch_m": 0.03, "size_m": 0.025, "rows": [{"labels": "ab", "y": 0.0}]},
            "keys": [{"label": "space", "x": 0, "y": -0.04, "shape": "rectangle", "size_m": [0.1, 0.02]}]}
    explicit = {"name": "r", "pose": {"position_m": [0.4, 0, -0.2]},
                "keys": [{"label": "a", "x": -0.015, "y": 0.0, "size_m": 0.025},
                         {"label": "b", "x": 0.015, "y": 0.0, "size_m": 0.025},
                         {"label": "space", "x": 0, "y": -0.04, "shape": "rectangle", "size_m": [0.1, 0.02]}]}
    a, b = parse_layout(rows), parse_layout(explicit)
    assert [k.model_dump() for k in a.keys] == [k.model_dump() for k in b.keys]


def _key(data, i, **changes):
    data = copy.deepcopy(data)
    data["keys"][i].update(changes)
    return data


BAD = [
    (_key(small_layout(), 1, x=-0.02), ["'a'", "'b'", "overlap"]),
    (_key(small_layout(), 1, label="a"), ["duplicate label 'a'"]),
    (_key(small_layout(), 0, size_m=-0.01), ["key 'a'", "size_m must be positive", "-0.01"]),
    (_key(small_layout(), 1, size_m=0), ["key 'b'", "size_m must be positive", "0"]),
    (_key(small_layout(), 0, shape="triangle"), ["keys[0] (key 'a').shape", "hexagon"]),
    (small_layout(keys=small_layout()["keys"][:2]), ["no 'space' key"]),
    (_key(small_layout(), 1, label="ab"), ["'ab'", "one printable"]),
    (_key(small_layout(), 1, label="\t"), ["'\\t'", "one printable"]),
    (_key(small_layout(), 0, x=0.9), ["key 'a'", "beyond the arm's reach", "m from the shoulder"]),
    (_key(small_layout(), 2, size_m=0.1), ["key 'space'", "rectangle needs size_m [width, height]"]),
    (small_layout(pose={"position_m": [0.4, 0.0]}), ["pose.position_m"]),
]


@pytest.mark.parametrize("data,fragments", BAD)
def test_bad_layouts_are_rejected_with_a_message(data, fragments):
    from vkbd.model.reach import check_reach

    with pytest.raises(VkbdError) as info:
        parse_layout(data, "bad.json", checks=[check_reach])
    msg = str(info.value)
    assert msg.startswith("bad.json: ")
    for f in fragments:
        assert f in msg, (f, msg)


def test_the_arms_reach_is_checked_by_the_commands_that_put_an_arm_on_the_layout(tmp_path):
    far = _key(small_layout(), 0, x=0.9)
    assert parse_layout(far, "far.json").keys[0].x == 0.9  # the layout layer knows no arm
    path = tmp_path / "far.json"
    path.write_text(json.dumps(far))
    assert_user_error(invoke("layout", "validate", path), "far.json: key 'a'", "beyond the arm's reach")


def test_overlap_message_names_both_keys_and_the_depth():
    with pytest.raises(VkbdError) as info:
        parse_layout(_key(small_layout(), 1, x=-0.02), "bad.json")
    assert "keys 'a' and 'b' overlap by" in str(info.value) and "mm" in str(info.value)


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_compiled_model(condition, tmp_path):
    lay = default_layout()
    xml = build_spec(lay, condition).to_xml()
    path = tmp_path / "m.xml"
    path.write_text(xml)
    m = mujoco.MjModel.from_xml_path(str(path))  # loads standalone
    assert m.nu == 7 and m.njnt == 7
    assert list(m.actuator_gear[:, 0]) == pytest.approx(list(C.PEAK_TORQUES))
    assert np.all(m.actuator_ctrlrange == [-1, 1])
    for j, spec in enumerate(C.JOINTS):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) == spec.name
        assert np.degrees(m.jnt_range[j]) == pytest.approx([spec.lower_deg, spec.upper_deg], abs=1e-3)
    key_bodies = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)]
    key_bodies = [b for b in key_bodies if b.startswith(C.KEY_BODY_PREFIX)]
    assert sorted(key_bodies) == sorted(C.KEY_BODY_PREFIX + k.label for k in lay.keys)
    # hexagon geometry: a 12-vertex prism, 25 mm across corners
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "key_q")
    assert m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_MESH
    mid = m.geom_dataid[gid]
    verts = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    assert m.mesh_vertnum[mid] == 12
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    world = d.geom_xpos[gid] + verts @ d.geom_xmat[gid].reshape(3, 3).T
    local = lay.to_keyboard(world)
    centre = np.array(lay.key("q").center)
    r = np.linalg.norm(local[:, :2] - centre, axis=1)
    assert r == pytest.approx(np.full(12, 0.0125), abs=1e-6)
    assert local[:, 2].min() == pytest.approx(-KEY_THICKNESS_M, abs=1e-6) and local[:, 2].max() == pytest.approx(0, abs=1e-6)
    # keyboard pose: 40 cm forward, 20 cm down, tilted 20 deg towards the user (normal leans back, -x)
    kb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, C.KEYBOARD_BODY)
    assert d.xpos[kb] == pytest.approx([0.40, 0.0, -0.20])
    normal = d.xmat[kb].reshape(3, 3)[:, 2]
    assert normal == pytest.approx([-np.sin(np.radians(20)), 0, np.cos(np.radians(20))], abs=1e-5)
    assert (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, C.SURFACE_GEOM) >= 0) == (condition == "surface")


def test_every_body_of_the_arm_can_touch_keys():
    m = compile_model(default_layout())
    idx = SceneIndex.of(m, default_layout())
    arm_bodies = {m.geom_bodyid[g] for g in np.flatnonzero(idx.geom_is_arm)}
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in arm_bodies}
    assert names == {"upper_arm", "forearm", "hand"}
    keys = np.flatnonzero(idx.geom_key >= 0)
    for g in np.flatnonzero(idx.geom_is_arm):
        for k in keys:
            assert (m.geom_contype[g] & m.geom_conaffinity[k]) or (m.geom_contype[k] & m.geom_conaffinity[g])


@pytest.mark.parametrize("path", LAYOUTS, ids=[p.stem for p in LAYOUTS])
def test_fingertip_reaches_every_key_within_joint_limits(path):
    lay = load_layout(path)
    m = compile_model(lay)
    idx = SceneIndex.of(m, lay)
    for key in lay.keys:
        target = lay.to_thorax([key.x, key.y, 0.0])
        q, err = solve_fingertip(m, idx, target, np.radians(READY_SEED_DEG))
        assert err < 1e-3, (key.label, err)
        assert np.all(q >= idx.joint_range[:, 0] - 1e-9) and np.all(q <= idx.joint_range[:, 1] + 1e-9)


def mirror_point(p) -> np.ndarray:
    """A thorax-frame point reflected about the mid-sagittal plane (y -> -y)."""
    q = np.array(p, dtype=float).copy()
    q[..., 1] *= -1.0
    return q


def test_mirror_round_trips():
    lay = default_layout()
    twice = mirror_layout(mirror_layout(lay))
    assert [k.model_dump() for k in twice.keys] == [k.model_dump() for k in lay.keys]
    assert twice.pose == lay.pose
    p = np.array([[0.4, 0.1, -0.2], [0.3, -0.2, 0.0]])
    assert mirror_point(mirror_point(p)) == pytest.approx(p)
    assert mirror_point(p)[:, 1] == pytest.approx(-p[:, 1])
    xy = np.array([[0.05, 0.01]])
    assert mirror_keyboard_xy(mirror_keyboard_xy(xy)) == pytest.approx(xy)
    # mirroring the keyboard is mirroring the world: key 'q' of the mirror sits at the mirror image of 'q'
    mir = mirror_layout(lay)
    q_world = lay.to_thorax([lay.key("q").center])[0]
    assert mir.to_thorax([mir.key("q").center])[0] == pytest.approx(mirror_point(q_world))


def test_cli_validate_overlap_one_line(tmp_path):
    bad = tmp_path / "overlap.json"
    bad.write_text(json.dumps(_key(small_layout(), 1, x=-0.02)))
    proc = invoke("layout", "validate", bad)
    assert_user_error(proc, "'a'", "'b'", "overlap")
    assert len(proc.stderr.strip().splitlines()) == 1


def test_cli_errors(tmp_path):
    assert_user_error(invoke("layout", "validate", tmp_path / "missing.json"), "missing.json", "not found")
    broken = tmp_path / "broken.json"
    broken.write_text('{"name": "x",\n "pose": }')
    assert_user_error(invoke("layout", "validate", broken), "broken.json", "line 2")
    assert_user_error(invoke("layout", "compile", ROOT / "layouts/dudley2019-hex.json", "-o", tmp_path / "m.xml",
                             "--condition", "underwater"), "underwater")
    assert not (tmp_path / "m.xml").exists()


def test_validate_reports_every_problem_one_line_each(tmp_path):
    data = small_layout()
    data["keys"][0]["size_m"] = -0.01  # key 'a'
    data["keys"][1]["label"] = "ab"
    data["pose"]["tilt_deg"] = float("nan")
    data["keys"].append(dict(data["keys"][2]))  # a second space bar
    f = tmp_path / "many.json"
    f.write_text(json.dumps(data))  # NaN is written as the JSON extension NaN, which json.loads reads
    proc = invoke("layout", "validate", f)
    assert_user_error(proc)
    lines = proc.stderr.strip().splitlines()
    assert any("keys[0] (key 'a'): size_m must be positive" in ln for ln in lines), lines
    assert any("keys[1] (key 'ab')" in ln and "one printable" in ln for ln in lines), lines
    assert any("pose.tilt_deg" in ln and "finite" in ln for ln in lines), lines
    assert any("duplicate label 'space'" in ln for ln in lines), lines
    assert all(ln.startswith(f"vkbd: error: {f}: ") for ln in lines)


def test_nan_in_the_pose_is_rejected():
    data = small_layout()
    data["pose"]["position_m"][1] = float("nan")
    with pytest.raises(VkbdError, match=r"pose.position_m\[1\]: Input should be a finite number"):
        parse_layout(data, "bad.json")


def test_negative_row_size_is_one_line_and_keys_are_named_as_written():
    data = json.loads((ROOT / "layouts/dudley2019-hex.json").read_text())
    assert data.get("rows") is not None
    bad = copy.deepcopy(data)
    bad["rows"]["size_m"] = -0.025
    with pytest.raises(VkbdError) as info:
        parse_layout(bad, "kb.json")
    assert str(info.value).splitlines() == ["kb.json: rows.size_m: size_m must be positive, got -0.025"]
    # a bad explicit key after 30 expanded ones is named by its own index and label
    bad = copy.deepcopy(data)
    bad["keys"][0]["x"] = "left"
    with pytest.raises(VkbdError) as info:
        parse_layout(bad, "kb.json")
    label = data["keys"][0]["label"]
    assert str(info.value).startswith(f"kb.json: keys[0] (key {label!r}).x: "), str(info.value)
    bad = copy.deepcopy(data)
    bad["rows"]["rows"][1]["labels"] = "as?fghjkl"
    with pytest.raises(VkbdError) as info:
        parse_layout(bad, "kb.json")
    assert "duplicate label '?'" in str(info.value)


def test_layout_with_a_byte_order_mark_loads(tmp_path):
    f = tmp_path / "bom.json"
    f.write_bytes(b"\xef\xbb\xbf" + json.dumps(small_layout()).encode())
    assert load_layout(f).name == small_layout()["name"]


def test_compile_refuses_to_overwrite_its_input(tmp_path):
    src = tmp_path / "my.json"
    src.write_text((ROOT / "layouts/dudley2019-hex.json").read_text())
    before = src.read_bytes()
    assert_user_error(invoke("layout", "compile", src, "-o", src), "is an input")
    assert src.read_bytes() == before


def test_cli_compile_and_show(tmp_path):
    for cond in ("mid-air", "surface"):
        out = tmp_path / f"{cond}.xml"
        proc = run_cli("layout", "compile", ROOT / "layouts/dudley2019-hex.json", "-o", out, "--condition", cond)
        assert proc.returncode == 0, proc.stderr
        m = mujoco.MjModel.from_xml_path(str(out))
        assert m.nu == 7 and sum(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).startswith("key_")
                                 for b in range(m.nbody)) >= 30
    png = tmp_path / "layout.png"
    proc = run_cli("layout", "show", ROOT / "layouts/dudley2019-hex.json", "-o", png)
    assert proc.returncode == 0, proc.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_help_lists_the_subcommands():
    proc = run_cli("--help")
    assert proc.returncode == 0
    for cmd in ("layout", "train", "simulate", "score", "tune"):
        assert cmd in proc.stdout


def test_a_space_key_with_a_bad_field_is_not_called_missing(tmp_path):
    data = json.loads((ROOT / "layouts/dudley2019-hex.json").read_text())
    data["keys"][0]["x"] = float("nan")  # the explicit space bar
    path = tmp_path / "kb.json"
    path.write_text(json.dumps(data))  # json writes NaN, as a hand-edited file may hold it
    r = invoke("layout", "validate", path)
    assert_user_error(r, "keys[0] (key 'space').x")
    assert "no 'space' key" not in r.stderr


def test_show_refuses_a_format_it_cannot_write_before_drawing(tmp_path):
    r = invoke("layout", "show", ROOT / "layouts/dudley2019-hex.json", "-o", tmp_path / "layout.xyz")
    assert_user_error(r, "-o", "layout.xyz", "expected one of", ".png", ".svg", ".pdf")
    assert not list(tmp_path.iterdir())
