
import numpy as np
import pandas as pd
import pytest

from conftest import ROOT, assert_user_error, run_cli
from vkbd.errors import VkbdError
from vkbd.layout import default_layout
from vkbd.simulate.engine import BETA, Episode, SimConfig, compose_touches, simulate
from vkbd.simulate.hands import assign_hands
from vkbd.simulate.phrases import read_phrases

TRACE_COLUMNS = ["dataset", "participant", "condition", "phrase_id", "repeat", "stimulus", "touch_index", "t_ms",
                 "x_m", "y_m", "key", "intended", "hand"]


def test_hand_assignment_rule():
    lay = default_layout()
    labels = ["t", "h", "e", "space", "b", "o", "space", "space"]
    # t: left half, h: right, e: left, space after a left key -> right, b sits on the centre line -> the other
    # hand than the previous (right) -> left, o right, space after right -> left, then right
    assert assign_hands(labels, lay) == ["left", "right", "left", "right", "left", "right", "left", "right"]
    assert assign_hands(labels, lay, hands=1) == ["right"] * len(labels)
    assert assign_hands(["space"], lay) == ["right"]


def test_compose_touches_scales_hand_alternation_by_beta():
    lay = default_layout()
    labels = list("abc")
    hands = ["left", "left", "right"]
    q = lay.key("q")
    eps = [Episode(0, (0.11, 0.0), 0.9), Episode(1, (0.09, 0.0), 0.4), Episode(2, (q.x, q.y), 0.5)]
    touches = compose_touches(lay, labels, hands, eps)
    assert [t["t_ms"] for t in touches] == pytest.approx([0.0, 400.0, 400.0 + 500.0 * BETA])
    # left-hand touches are reflected back: x -> -x
    assert touches[0]["x_m"] == pytest.approx(-0.11) and touches[2]["x_m"] == pytest.approx(q.x)
    assert touches[2]["key"] == "q"
    # an unregistered character's time still passes
    eps[1] = Episode(-1, (np.nan, np.nan), 3.0)
    t = compose_touches(lay, labels, hands, eps)
    assert len(t) == 2 and t[1]["t_ms"] == pytest.approx((3.0 + 0.5) * 1000 * BETA)


def test_read_phrases_errors(tmp_path):
    lay = default_layout()
    f = tmp_path / "p.txt"
    f.write_text("hello world\nHello, World\n\nbye 2\n")
    with pytest.raises(VkbdError) as info:
        read_phrases(f, lay)
    msg = str(info.value)
    assert "'H' (line 2)" in msg and "',' (line 2)" in msg and "'W' (line 2)" in msg and "'2' (line 4)" in msg
    with pytest.raises(VkbdError) as info:
        read_phrases(f, lay, lowercase=True)
    assert "'H'" not in str(info.value) and "','" in str(info.value)
    phrases, lines, warnings = read_phrases(f, lay, lowercase=True, skip_unsupported=True)
    assert phrases == ["hello world"] and lines == [1] and "skipped 2 phrase(s)" in warnings[0]
    (tmp_path / "empty.txt").write_text("\n \n")
    with pytest.raises(VkbdError, match="empty"):
        read_phrases(tmp_path / "empty.txt", lay)
    (tmp_path / "bin.txt").write_bytes(b"\x00\x01binary")
    with pytest.raises(VkbdError, match="binary"):
        read_phrases(tmp_path / "bin.txt", lay)


def test_simulation_schema_and_determinism(random_policy):
    lay = default_layout()
    phrases = ["ab c", "hi"]
    cfg = SimConfig(condition="mid-air", seed=1, workers=1)
    t1, p1 = simulate(lay, phrases, random_policy, cfg)
    t2, p2 = simulate(lay, phrases, random_policy, cfg)
    assert list(t1.columns) == TRACE_COLUMNS
    assert {"stimulus", "typed", "duration_ms", "wpm", "cer", "iki_ms"} <= set(p1.columns)
    pd.testing.assert_frame_equal(t1, t2)
    pd.testing.assert_frame_equal(p1, p2)
    assert len(p1) == 2 and set(p1["stimulus"]) == set(phrases)
    for _, g in t1.groupby(["phrase_id", "repeat"]):
        assert g["t_ms"].iloc[0] == 0.0 and np.all(np.diff(g["t_ms"]) >= 0)
        assert list(g["touch_index"]) == list(range(len(g)))
    t3, _ = simulate(lay, phrases, random_policy, SimConfig(condition="mid-air", seed=2, workers=1))
    assert not (len(t3) == len(t1) and np.allclose(t3[["x_m", "y_m"]], t1[["x_m", "y_m"]]))


def test_cli_bad_input(tmp_path, random_policy):
    phrases = tmp_path / "p.txt"
    phrases.write_text("hello\nWhat?\n")
    layout = ROOT / "layouts/dudley2019-hex.json"
    assert_user_error(run_cli("simulate", layout, phrases, "--policy", random_policy), "'W' (line 2)")
    assert_user_error(run_cli("simulate", layout, phrases, "--policy", random_policy, "--condition", "surface",
                              "--lowercase"), "trained for condition 'mid-air'")
    # a damaged policy file
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    for f in random_policy.iterdir():
        (damaged / f.name).write_bytes(f.read_bytes())
    w = damaged / "actor.safetensors"
    w.write_bytes(w.read_bytes()[:-10] + b"0123456789")
    assert_user_error(run_cli("simulate", layout, phrases, "--policy", damaged, "--lowercase"), "sha256", "damaged")
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    assert_user_error(run_cli("simulate", layout, empty, "--policy", random_policy), "empty")
    # an existing output is not touched when the run fails
    out = tmp_path / "t.csv"
    out.write_text("precious")
    assert_user_error(run_cli("simulate", layout, phrases, "--policy", random_policy, "-o", out), "'W'")
    assert out.read_text() == "precious"


def test_cli_writes_both_tables_next_to_the_phrases(tmp_path, random_policy):
    phrases = tmp_path / "p.txt"
    phrases.write_text("ab\n")
    proc = run_cli("simulate", ROOT / "layouts/dudley2019-hex.json", phrases, "--policy", random_policy,
                   "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "p-traces.csv").is_file() and (tmp_path / "p-traces-phrases.csv").is_file()
    assert "WPM" in proc.stdout and "CER" in proc.stdout


def test_video_is_written_and_decodes(tmp_path, random_policy):
    imageio = pytest.importorskip("imageio.v2")
    from vkbd.simulate.video import render_phrase

    path = render_phrase(default_layout(), "mid-air", random_policy, "ab", tmp_path / "v.mp4", max_seconds=1.0)
    frames = [f for f in imageio.get_reader(str(path))]
    assert len(frames) >= 10 and frames[0].shape == (240, 640, 3)
    assert np.std(frames[-1]) > 5  # not a blank frame
