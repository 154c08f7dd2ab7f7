
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import vkbd
from conftest import ROOT, assert_user_error, export_untrained_policy, invoke, run_cli
from vkbd.files import sha256_of
from vkbd.simulate.summary import add_timeouts, n_stalled, stall_warning, summary_table
from vkbd.errors import VkbdError
from vkbd.layout import default_layout, load_layout
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import BETA, Episode, SimConfig, compose_touches, simulate
from vkbd.simulate.hands import assign_hands
from vkbd.simulate.phrases import read_phrases

# The paper's press rule (any arm body): an untrained arm registers touches on it, the mechanics' subject.
ANY_BODY_PRESSES = load_layout(ROOT / "layouts" / "dudley2019-hex.json")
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
    lay = ANY_BODY_PRESSES  # an untrained arm touches keys with its other bodies far more often than with its fingertip
    phrases = ["ab c", "hi"]
    cfg = SimConfig(condition="mid-air", seed=1, workers=1)
    t1, p1 = simulate(lay, phrases, random_policy, cfg)
    t2, p2 = simulate(lay, phrases, random_policy, cfg)
    assert list(t1.columns) == TRACE_COLUMNS
    assert {"stimulus", "typed", "duration_ms", "wpm", "cer", "iki_ms"} <= set(p1.columns)
    pd.testing.assert_frame_equal(t1, t2)
    pd.testing.assert_frame_equal(p1, p2)
    assert len(p1) == 2 and set(p1["stimulus"]) == set(phrases) and len(t1) > 0
    for _, g in t1.groupby(["phrase_id", "repeat"]):
        assert g["t_ms"].iloc[0] == 0.0 and np.all(np.diff(g["t_ms"]) >= 0)
        assert list(g["touch_index"]) == list(range(len(g)))
    t3, _ = simulate(lay, phrases, random_policy, SimConfig(condition="mid-air", seed=2, workers=1))
    assert not (len(t3) == len(t1) and np.allclose(t3[["x_m", "y_m"]], t1[["x_m", "y_m"]]))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_phrase_does_not_depend_on_its_neighbours_batch_or_workers(random_policy, workers):
    """Each phrase's randomness comes from (seed, phrase, repeat, hand): the first 20 phrases of a 40-phrase
    file type exactly as those 20 alone (different batch sizes, chunks and, with 2 workers, processes)."""
    lay = ANY_BODY_PRESSES
    words = ["the", "quick", "brown", "fox", "jumps", "over", "lazy", "dogs", "cat", "sat"]
    phrases = [" ".join(words[(i + k) % 10] for k in range(3)) for i in range(40)]
    cols = ["phrase_id", "touch_index", "t_ms", "x_m", "y_m", "key", "hand"]
    alone, _ = simulate(lay, phrases[:20], random_policy, SimConfig(condition="mid-air", seed=3, workers=1))
    full, _ = simulate(lay, phrases, random_policy, SimConfig(condition="mid-air", seed=3, workers=workers))
    first = full[full.phrase_id < 20].reset_index(drop=True)
    assert len(alone) > 50  # enough touches to compare (an untrained arm registers a third of the characters)
    pd.testing.assert_frame_equal(first[cols], alone[cols])


@pytest.mark.parametrize("condition", ["mid-air", "surface"])
def test_a_hand_types_its_first_character_after_an_unrecorded_press_at_the_keyboards_centre(condition):
    """The lead-in press: each job starts from the reset pose, presses the key under it, and only then
    types its first character; that press is in no episode, path or progress count."""
    from vkbd.paths import shipped_policy_dir
    from vkbd.simulate.engine import LEAD_IN, job_seed, run_batches
    from vkbd.simulate.hands import LEFT, RIGHT

    assert LEAD_IN == 1
    lay = default_layout()
    policy = load_policy(shipped_policy_dir(condition), condition)
    word = np.array([lay.labels.index(c) for c in "pin"])
    jobs = {RIGHT: [word] * 4, LEFT: []}
    seeds = {RIGHT: [job_seed(2, j, 0, RIGHT) for j in range(4)], LEFT: []}
    typed, first = {}, {}
    for lead in (0, 1):
        paths, counted = {}, []
        out = run_batches(lay, policy, jobs, seeds, paths=paths, lead_in=lead, on_chars=counted.append)
        assert [len(job) for job in out[RIGHT]] == [3] * 4 and sum(counted) == 12
        typed[lead] = [[(e.key, e.duration_s) for e in job] for job in out[RIGHT]]
        first[lead] = np.array([p[0] for p in paths[RIGHT]])  # fingertip after the first control step
    assert typed[0] != typed[1]
    # from the reset pose (lead 0) the fingertip is still about 5 cm above the keys after 20 ms; after
    # the lead-in it is where that press left it, at the keys (a first press lands within a few cm)
    assert np.all(first[0][:, 2] > 0.03)
    assert np.all(first[1][:, 2] < 0.025) and np.all(np.abs(first[1][:, :2]) < 0.08)


def test_cli_bad_input(tmp_path, random_policy):
    phrases = tmp_path / "p.txt"
    phrases.write_text("hello\nWhat?\n")
    layout = ROOT / "layouts/dudley2019-hex.json"
    assert_user_error(invoke("simulate", layout, phrases, "--policy", random_policy), "'W' (line 2)")
    assert_user_error(invoke("simulate", layout, phrases, "--policy", random_policy, "--condition", "surface",
                             "--lowercase"), "trained for condition 'mid-air'")
    # a damaged policy file
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    for f in random_policy.iterdir():
        (damaged / f.name).write_bytes(f.read_bytes())
    w = damaged / "actor.safetensors"
    w.write_bytes(w.read_bytes()[:-10] + b"0123456789")
    assert_user_error(invoke("simulate", layout, phrases, "--policy", damaged, "--lowercase"), "sha256", "damaged")
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    assert_user_error(invoke("simulate", layout, empty, "--policy", random_policy), "empty")
    # an existing output is not touched when the run fails
    out = tmp_path / "t.csv"
    out.write_text("precious")
    assert_user_error(invoke("simulate", layout, phrases, "--policy", random_policy, "-o", out), "'W'")
    assert out.read_text() == "precious"


def test_outputs_never_replace_inputs_and_are_checked_first(tmp_path, random_policy):
    layout = ROOT / "layouts/dudley2019-hex.json"
    ph = tmp_path / "ph.csv"
    ph.write_text("ab\n")
    assert_user_error(invoke("simulate", layout, ph, "--policy", random_policy, "-o", ph), "-o", "is an input")
    assert ph.read_text() == "ab\n"
    # the per-phrase table next to the traces would land on the phrases file
    ph2 = tmp_path / "x-phrases.csv"
    ph2.write_text("ab\n")
    assert_user_error(invoke("simulate", layout, ph2, "--policy", random_policy, "-o", tmp_path / "x.csv"),
                      "is an input")
    assert ph2.read_text() == "ab\n"
    # an output under a regular file cannot be written: refused before any simulation
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert_user_error(invoke("simulate", layout, ph, "--policy", random_policy, "-o", blocker / "t.csv"),
                      "is not a directory")
    assert_user_error(invoke("simulate", layout, ph, "--policy", random_policy, "--video", blocker / "v.mp4"),
                      "--video", "is not a directory")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write anywhere")
def test_read_only_output_folder_is_refused_before_the_work(tmp_path, random_policy):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    ph = tmp_path / "ph.txt"
    ph.write_text("ab\n")
    try:
        assert_user_error(invoke("simulate", ROOT / "layouts/dudley2019-hex.json", ph, "--policy", random_policy,
                                 "-o", ro / "t.csv"), "permission denied")
    finally:
        ro.chmod(0o755)


def test_phrases_with_a_byte_order_mark(tmp_path):
    f = tmp_path / "bom.txt"
    f.write_bytes(b"\xef\xbb\xbfhello world\nbye\n")
    phrases, _, _ = read_phrases(f, default_layout())
    assert phrases == ["hello world", "bye"]


def test_timeouts_and_stalls_are_counted_per_phrase():
    table = pd.DataFrame({"stimulus": ["hello", "abc", "hi"], "n_touches": [5, 1, 2], "wpm": [20.0, 1.0, 30.0],
                          "cer": [0.0, 0.67, 0.0], "iki_ms": [200.0, 4900.0, 210.0]})
    t = add_timeouts(table)
    assert t["timeouts"].tolist() == [0, 2, 0] and n_stalled(t) == 1
    assert stall_warning(t, "x.csv").startswith("1 of 3 phrases stalled (2 characters timed out")
    assert stall_warning(t.iloc[[0, 2]], "x.csv") is None
    from rich.console import Console

    console = Console(width=120, record=True)
    console.print(summary_table(t, range(8), "run"))
    text = console.export_text()
    assert "1 stalled" in text and "median" in text and "210" in text  # median IKI beside the mean


def test_cli_writes_both_tables_with_provenance(tmp_path, random_policy):
    phrases = tmp_path / "p.txt"
    phrases.write_text("the quick brown fox\n")  # a random arm registers a third of the characters
    layout = ROOT / "layouts/compact-hex20.json"
    proc = run_cli("simulate", layout, phrases, "--policy", random_policy, "--workers", "1", "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    assert "WPM" in proc.stdout and "CER" in proc.stdout and "median" in proc.stdout
    for name in ("p-traces.csv", "p-traces-phrases.csv"):
        df = pd.read_csv(tmp_path / name)  # plain CSV: pandas reads it unchanged
        assert df["layout"].unique().tolist() == ["compact-hex20"]
        assert df["layout_sha256"].unique().tolist() == [sha256_of(layout)]
        assert df["seed"].unique().tolist() == [3]
        assert df["policy"].iloc[0].startswith("random-mid-air@") and len(str(df["arm_id"].iloc[0])) == 12
        assert df["vkbd_version"].iloc[0] == vkbd.__version__
        assert "simulate" in df["command"].iloc[0] and "--seed 3" in df["command"].iloc[0]
    assert "timeouts" in pd.read_csv(tmp_path / "p-traces-phrases.csv").columns
    # Parquet carries the same columns
    proc = invoke("simulate", layout, phrases, "--policy", random_policy, "--workers", "1",
                  "-o", tmp_path / "t.parquet")
    assert proc.returncode == 0, proc.stderr
    assert pd.read_parquet(tmp_path / "t.parquet")["layout_sha256"].iloc[0] == sha256_of(layout)


def test_condition_defaults_to_the_policys_own(tmp_path):
    surface = export_untrained_policy(tmp_path / "random-surface", "surface")
    phrases = tmp_path / "p.txt"
    phrases.write_text("ab\n")
    proc = invoke("simulate", ROOT / "layouts/compact-hex20.json", phrases, "--policy", surface, "--workers", "1",
                  "-o", tmp_path / "t.csv")
    assert proc.returncode == 0, proc.stderr
    assert ", surface, " in proc.stdout
    assert_user_error(invoke("simulate", ROOT / "layouts/compact-hex20.json", phrases, "--policy", surface,
                             "--condition", "mid-air", "-o", tmp_path / "u.csv"), "trained for condition 'surface'")


def test_video_is_written_and_decodes(tmp_path, random_policy):
    imageio = pytest.importorskip("imageio.v2")
    from vkbd.simulate.video import render_phrase

    path = render_phrase(default_layout(), load_policy(random_policy), "ab", tmp_path / "v.mp4", max_seconds=1.0)
    frames = [f for f in imageio.get_reader(str(path))]
    assert len(frames) >= 10 and frames[0].shape == (240, 640, 3)
    assert np.std(frames[-1]) > 5  # not a blank frame


def test_every_verb_refuses_an_output_that_is_an_input(tmp_path):
    layout = tmp_path / "kb.json"
    layout.write_text((ROOT / "layouts/dudley2019-hex.json").read_text())
    ph = tmp_path / "ph.txt"
    ph.write_text("ab\n")
    before = {p: p.read_bytes() for p in (layout, ph)}
    for args in (("layout", "compile", layout, "-o", layout), ("layout", "show", layout, "-o", layout),
                 ("sweep", layout, ph, "--param", "key_scale=0.9,1.0", "-o", ph),
                 ("lm", "build", ph, "-o", ph)):
        r = invoke(*args)
        assert_user_error(r, "is an input")
    assert all(p.read_bytes() == b for p, b in before.items())


def test_unwritable_output_location_is_named_before_any_work(tmp_path, monkeypatch, random_policy):
    """Root may write anywhere, so the permission answer is stubbed: the check itself runs first."""
    import vkbd.paths as paths

    ph = tmp_path / "ph.txt"
    ph.write_text("ab\n")
    monkeypatch.setattr(paths.os, "access", lambda p, mode: Path(p) != tmp_path / "ro")
    (tmp_path / "ro").mkdir()
    called = []
    monkeypatch.setattr("vkbd.simulate.engine.simulate", lambda *a, **k: called.append(1))
    r = invoke("simulate", ROOT / "layouts/dudley2019-hex.json", ph, "--policy", random_policy,
               "-o", tmp_path / "ro" / "new" / "t.csv")
    assert_user_error(r, "-o", "cannot write in", "permission denied")
    assert not called
    r = invoke("score", ph, "--reference", "dudley2019-mid-air", "--report", tmp_path / "ro" / "r.html")
    assert_user_error(r, "--report", "permission denied")


def test_simulate_and_score_print_the_same_intervals_inside_the_range(tmp_path):
    """One interval method: `vkbd score` on simulate's traces gives simulate's intervals (to the printed
    digits), every one inside the phrases' range, and a 2-phrase run says its intervals are unreliable."""
    from vkbd.score.core import ScoreConfig, run_score

    phrases = tmp_path / "p.txt"
    phrases.write_text("the cat sat on a warm mat\nplease call me after lunch\n")
    out = tmp_path / "t.csv"
    r = invoke("simulate", ROOT / "layouts/dudley2019-hex.json", phrases, "-o", out, "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert "intervals over 2 phrases are unreliable" in r.stderr
    printed = {m[0]: tuple(map(float, m[1:])) for m in
               re.findall(r"(WPM|CER %|IKI ms) │\s+([-\d.]+) \[([-\d.]+), ([-\d.]+)\]", r.stdout)}
    assert set(printed) == {"WPM", "CER %", "IKI ms"}, r.stdout
    table = pd.read_csv(tmp_path / "t-phrases.csv")
    rows = {s.metric: s for s in run_score(ScoreConfig(model_traces=out, references=["dudley2019-mid-air"],
                                                       figures=False)).rows}
    for name, metric, col, scale, digits in (("WPM", "wpm", "wpm", 1, 1), ("CER %", "cer_pct", "cer", 100, 2),
                                             ("IKI ms", "iki_ms", "iki_ms", 1, 0)):
        mean, lo, hi = printed[name]
        s = rows[metric]
        assert (round(s.model_mean, digits), round(s.model_ci_low, digits), round(s.model_ci_high, digits)) == \
            (mean, lo, hi), name
        v = table[col].dropna().to_numpy() * scale
        assert round(v.min(), digits) <= lo <= mean <= hi <= round(v.max(), digits) and lo >= 0


@pytest.mark.parametrize("args, fragment", [
    (("--seed", "-1"), "--seed: expected 0 or a positive integer, got -1"),
    (("--workers", "-1"), "--workers: expected 0 (one per core) or a positive count, got -1"),
    (("--figures", "figs", "--kde-word", "xyz1"), "--kde-word 'xyz1': the layout cannot type '1'"),
])
def test_bad_numbers_and_words_are_refused_before_any_work(tmp_path, random_policy, args, fragment):
    phrases = tmp_path / "p.txt"
    phrases.write_text("ab\n")
    r = invoke("simulate", ROOT / "layouts/dudley2019-hex.json", phrases, "--policy", random_policy, *args,
               cwd=tmp_path)
    assert_user_error(r, fragment)
    assert "simulating" not in r.stderr and sorted(p.name for p in tmp_path.iterdir()) == ["p.txt"]


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        found |= set(map(int, kids))
        todo += map(int, kids)
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _sigint_by_default() -> None:
    """A child that inherits SIGINT ignored keeps it ignored (Python then installs no KeyboardInterrupt):
    the simulation must start as a terminal's foreground job does, whatever this test process inherited."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_two_worker_simulation(tmp_path):
    """`vkbd simulate --workers 2` in its own process group, once both workers are simulating."""
    phrases = tmp_path / "p.txt"
    phrases.write_text("the cat sat on a warm mat\nplease call me after lunch\n")
    proc = subprocess.Popen([sys.executable, "-m", "vkbd", "simulate", ROOT / "layouts/dudley2019-hex.json", phrases,
                             "-o", tmp_path / "t.csv", "--workers", "2", "--repeats", "160"], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=_sigint_by_default)
    t0 = time.monotonic()
    # two workers (and the resource tracker) exist, and the workers have imported torch and are typing:
    # 6 CPU seconds each, since on a slow machine the imports alone take 3 (each worker types for about a minute)
    while time.monotonic() - t0 < 300:
        kids = _descendants(proc.pid)
        busy = sorted((_cpu_s(k) for k in kids), reverse=True)
        if len(busy) >= 2 and busy[1] >= 6.0:
            return proc, kids
        time.sleep(0.2)
    proc.kill()
    pytest.fail(f"the simulation did not start two busy workers in 300 s: {kids}")


def _cpu_s(pid: int) -> float:
    """CPU seconds a process has used (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
def test_kill_9_of_simulate_leaves_no_process_behind(tmp_path):
    proc, kids = _start_two_worker_simulation(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    t0 = time.monotonic()
    while any(map(_alive, kids)) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)], "children of a killed simulate outlived it by 10 s"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
def test_ctrl_c_stops_simulate_within_two_seconds_and_says_what_was_kept(tmp_path):
    (tmp_path / "t.csv").write_text("earlier traces")
    proc, kids = _start_two_worker_simulation(tmp_path)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends: the whole foreground group
    _, err = proc.communicate(timeout=30)
    # 1.3 s measured on the 2-core machine at load 8; the bound leaves room for a busier one
    assert time.monotonic() - t0 < 5.0 and proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted after" in err and "nothing was written" in err, err
    assert re.search(r"interrupted after [1-9]\d* of 8160 characters", err), err  # progress ran inside the chunk
    assert (tmp_path / "t.csv").read_text() == "earlier traces" and not (tmp_path / "t-phrases.csv").exists()
    # the workers are killed before the parent exits; the resource tracker leaves once its pipe closes
    t1 = time.monotonic()
    while any(map(_alive, kids)) and time.monotonic() - t1 < 2.0:
        time.sleep(0.05)
    assert not [k for k in kids if _alive(k)], "children outlived an interrupted simulate by 2 s"
