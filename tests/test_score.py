"""`vkbd score`: z-scores and percentiles on hand-computed data, both CSV forms, --map, references, CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vkbd.errors import VkbdError
from vkbd.score.core import ScoreConfig, run_score
from vkbd.score.readers import parse_map, read_dataset
from vkbd.score.references import REFERENCES, get_reference
from vkbd.score.stats import (BootstrapConfig, empirical_percentile, more_typical_than,
                              score_against_reference, z_score)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import invoke  # noqa: E402
from test_score_data import HAND_PHRASES, synth_touches, write_csv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def score_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vkbd", "score", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or REPO, timeout=120)


def vkbd(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vkbd", "score", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or REPO, timeout=120)


def score_cli(*args):
    """`vkbd score ARGS` in this process (CliRunner): same errors and exit codes, no interpreter start."""
    return invoke("score", *args)


def assert_user_error(proc, *fragments):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in proc.stderr, (f, proc.stderr)


# Model per-phrase file: WPM 40 and 60 (durations 3 s, 2 s for 11 characters), CER 0, IKI 300 and 200.
HAND_MODEL = pd.DataFrame([
    ("vkbd-sim", "model", "abcdefghijk", "abcdefghijk", 3000.0, 300.0),
    ("vkbd-sim", "model", "abcdefghijk", "abcdefghijk", 2000.0, 200.0),
], columns=["dataset", "participant", "stimulus", "typed", "duration_ms", "iki_ms"])


@pytest.fixture
def hand(tmp_path):
    return write_csv(HAND_MODEL, tmp_path / "model-phrases.csv"), write_csv(HAND_PHRASES, tmp_path / "users.csv")


def rows_by_metric(result):
    return {r.metric: r for r in result.rows}


# ---------------------------------------------------------------- stats on a hand-computed dataset

def test_z_scores_and_percentiles_hand_computed(hand):
    model, users = hand
    res = run_score(ScoreConfig(model_traces=model, users=users, figures=False))
    r = rows_by_metric(res)
    # Participant means: WPM 45, 50, 80; CER 1/22, 0, 1/11 (x100); IKI 300, 240, 150.
    assert r["wpm"].users_mean == pytest.approx(175 / 3)
    assert r["wpm"].users_std == pytest.approx(math.sqrt((13.3333333**2 + 8.3333333**2 + 21.6666667**2) / 2))
    assert r["wpm"].users_std == pytest.approx(18.9297, abs=1e-3)
    assert r["wpm"].model_mean == pytest.approx(50.0)
    assert r["wpm"].z == pytest.approx((50 - 175 / 3) / 18.92969, abs=1e-4)  # -0.4402
    assert r["wpm"].percentile == pytest.approx(50.0)  # p1 below, p2 tied (counts half): 1.5 / 3
    assert r["wpm"].n_participants == 3 and r["wpm"].n_model_phrases == 2

    assert r["cer_pct"].users_mean == pytest.approx(100 / 22)
    assert r["cer_pct"].users_std == pytest.approx(100 / 22)
    assert r["cer_pct"].model_mean == 0.0
    assert r["cer_pct"].z == pytest.approx(-1.0)
    assert r["cer_pct"].percentile == pytest.approx(100 * 0.5 / 3)  # tied with p2 only

    assert r["iki_ms"].users_mean == pytest.approx(230.0)
    assert r["iki_ms"].users_std == pytest.approx(math.sqrt(5700.0))
    assert r["iki_ms"].z == pytest.approx(20 / math.sqrt(5700.0))
    assert r["iki_ms"].percentile == pytest.approx(200 / 3)
    assert not any(x.users_std_derived for x in res.rows)
    # Bootstrap interval of the model's two WPMs (40, 60): inside [40, 60] and around 50.
    assert 40.0 <= r["wpm"].model_ci_low < 50.0 < r["wpm"].model_ci_high <= 60.0


def test_participant_mean_first_not_pooled(tmp_path):
    """A participant with many phrases counts once: the mean is over participant means."""
    rows = [("a", "abcdefghijk", "abcdefghijk", 4000.0)] * 9 + [("b", "abcdefghijk", "abcdefghijk", 2000.0)]
    users = write_csv(pd.DataFrame(rows, columns=["participant", "stimulus", "transcribed", "duration_ms"]),
                      tmp_path / "u.csv")
    model = write_csv(HAND_MODEL, tmp_path / "m.csv")
    r = rows_by_metric(run_score(ScoreConfig(model_traces=model, users=users, figures=False)))
    assert r["wpm"].users_mean == pytest.approx((30 + 60) / 2)  # pooled would be 33
    assert r["iki_ms"].n_participants == 0 and math.isnan(r["iki_ms"].z)  # no iki_ms, no n_touches


def test_stats_units():
    assert z_score(5.0, 3.0, 2.0) == 1.0
    assert math.isnan(z_score(5.0, 3.0, 0.0)) and math.isnan(z_score(5.0, 3.0, math.nan))
    v = np.array([1.0, 2.0, 3.0, 4.0])
    assert empirical_percentile(v, 2.5) == 50.0
    assert empirical_percentile(v, 3.0) == pytest.approx(62.5)
    assert empirical_percentile(v, 0.0) == 0.0 and empirical_percentile(v, 9.0) == 100.0
    assert more_typical_than(v, 2.5) == 100.0 and more_typical_than(v, 4.0) == 0.0


# ---------------------------------------------------------------- readers: both forms, --map

def per_touch_hand() -> pd.DataFrame:
    """Two phrases of one participant, rows deliberately out of touch order."""
    rows = [
        # phrase 0: stimulus "abc", typed "abx" at 0, 250, 600 ms: WPM 2/0.6*12 = 40, CER 1/3, IKI 300
        ("s", "p", "mid-air", 0, 0, "abc", 2, 600.0, 0.0, 0.0, "x", "c", "left"),
        ("s", "p", "mid-air", 0, 0, "abc", 0, 0.0, 0.0, 0.0, "a", "a", "left"),
        ("s", "p", "mid-air", 0, 0, "abc", 1, 250.0, 0.0, 0.0, "b", "b", "left"),
        # phrase 1: stimulus "hi", typed "h i" at 0, 100, 400 ms: WPM 2/0.4*12 = 60, CER 1/2, IKI 200
        ("s", "p", "mid-air", 1, 0, "hi", 0, 0.0, 0.0, 0.0, "h", "h", "right"),
        ("s", "p", "mid-air", 1, 0, "hi", 1, 100.0, 0.0, 0.0, "space", "i", "right"),
        ("s", "p", "mid-air", 1, 0, "hi", 2, 400.0, 0.0, 0.0, "i", "i", "right"),
    ]
    return pd.DataFrame(rows, columns=["dataset", "participant", "condition", "phrase_id", "repeat", "stimulus",
                                       "touch_index", "t_ms", "x_m", "y_m", "key", "intended", "hand"])


def test_per_touch_form_metrics(tmp_path):
    ds = read_dataset(write_csv(per_touch_hand(), tmp_path / "t.csv"), "users")
    assert ds.form == "per-touch" and ds.n_rows == 6 and len(ds.sha256) == 64
    p = ds.phrases.sort_values("phrase_id")
    assert p["typed"].tolist() == ["abx", "h i"]
    assert p["wpm"].tolist() == pytest.approx([40.0, 60.0])
    assert p["cer"].tolist() == pytest.approx([1 / 3, 1 / 2])
    assert p["iki_ms"].tolist() == pytest.approx([300.0, 200.0])
    assert p["duration_ms"].tolist() == [600.0, 400.0]
    assert sorted(ds.intervals["iki_ms"].tolist()) == [100.0, 250.0, 300.0, 350.0]
    assert ds.touches is not None and len(ds.touches) and set(ds.touches["target"]) == {"a", "b", "c", "h", "i"}


def test_both_forms_give_the_same_scores(tmp_path):
    model = write_csv(synth_touches({"m": 320.0}, seed=5, error_rate=0.1), tmp_path / "model.csv")
    users_touch = synth_touches({f"u{i}": 240.0 + 25 * i for i in range(5)}, dataset="study", seed=6,
                                error_rate=0.15)
    t_path = write_csv(users_touch, tmp_path / "users-touch.csv")
    # The same users as a per-phrase table, built independently with pandas.
    rows = []
    for (pid, ph), g in users_touch.groupby(["participant", "phrase_id"]):
        g = g.sort_values("touch_index")
        rows.append(dict(participant=pid, stimulus=g["stimulus"].iloc[0],
                         transcribed="".join(" " if k == "space" else k for k in g["key"]),
                         duration_ms=g["t_ms"].iloc[-1] - g["t_ms"].iloc[0],
                         iki_ms=np.diff(g["t_ms"]).mean(), condition="mid-air"))
    p_path = write_csv(pd.DataFrame(rows), tmp_path / "users-phrase.csv")
    a = run_score(ScoreConfig(model_traces=model, users=t_path, figures=False))
    b = run_score(ScoreConfig(model_traces=model, users=p_path, figures=False))
    assert [i.form for i in a.inputs] == ["per-touch", "per-touch"]
    assert [i.form for i in b.inputs] == ["per-touch", "per-phrase"]
    for ra, rb in zip(a.rows, b.rows):
        assert ra.metric == rb.metric
        assert ra.users_mean == pytest.approx(rb.users_mean) and ra.users_std == pytest.approx(rb.users_std)
        assert ra.z == pytest.approx(rb.z) and ra.percentile == pytest.approx(rb.percentile)
    assert rows_by_metric(a)["cer_pct"].users_mean > 0  # errors were injected


def test_wpm_column_instead_of_duration(tmp_path):
    df = pd.DataFrame({"participant": ["a", "b"], "stimulus": ["hello", "hello"], "transcribed": ["hello", "hellp"],
                       "wpm": ["30", "50"]})
    ds = read_dataset(write_csv(df, tmp_path / "u.csv"), "users")
    assert ds.phrases["wpm"].tolist() == [30.0, 50.0]
    assert ds.phrases["cer"].tolist() == [0.0, 0.2]


def test_keystroke_log_with_map(tmp_path):
    log = pd.DataFrame({
        "PARTICIPANT_ID": ["P01", "P01", "P02", "P03"],
        "SENTENCE": ["abcdefghijk"] * 4,
        "USER_INPUT": ["abcdefghijk", "abcdefghijx", "abcdefghijk", "abcdefghijk"],
        "duration": [4000, 2000, 2400, 1500],
        "KEYS": [11, 11, 11, 11],
    })
    path = write_csv(log, tmp_path / "log.csv")
    mapping = ["participant=PARTICIPANT_ID", "stimulus=SENTENCE", "transcribed=USER_INPUT", "duration_ms=duration",
               "n_touches=KEYS"]
    res = run_score(ScoreConfig(model_traces=write_csv(HAND_MODEL, tmp_path / "m.csv"), users=path,
                                mapping=mapping, figures=False))
    r = rows_by_metric(res)
    assert r["wpm"].users_mean == pytest.approx((45 + 50 + 80) / 3)
    assert r["iki_ms"].users_mean == pytest.approx((300 + 240 + 150) / 3)  # duration / (n_touches - 1)
    assert res.inputs[1].mapped["participant"] == "PARTICIPANT_ID"
    # Without --map the same file is rejected with the columns named and a --map hint.
    with pytest.raises(VkbdError) as exc:
        read_dataset(path, "users")
    msg = str(exc.value)
    assert "found columns: PARTICIPANT_ID, SENTENCE, USER_INPUT, duration, KEYS" in msg
    assert "missing: participant, stimulus, transcribed" in msg
    assert "--map participant=PARTICIPANT_ID" in msg


def test_parse_map_errors():
    assert parse_map(["participant=PID", "stimulus = S"]) == {"PID": "participant", "S": "stimulus"}
    with pytest.raises(VkbdError, match="expected NEW=OLD"):
        parse_map(["participant"])
    with pytest.raises(VkbdError, match="did you mean 'participant'"):
        parse_map(["particpant=PID"])
    with pytest.raises(VkbdError, match="mapped twice"):
        parse_map(["participant=A", "participant=B"])


# ---------------------------------------------------------------- published references

@pytest.mark.parametrize("name, stds", [
    ("dudley2019-mid-air", {"iki_ms": 84.3, "cer_pct": 6.9, "wpm": 11.2}),
    ("dudley2019-surface", {"iki_ms": 88.0, "cer_pct": 10.6, "wpm": 20.1}),
])
def test_reference_stds_are_derived_from_the_papers_z_scores(name, stds):
    ref = get_reference(name)
    for metric, std in stds.items():
        m = ref.metrics[metric]
        assert m.std == pytest.approx(std, abs=0.05)
        lo, hi = m.std_range
        assert lo <= m.std <= hi
        # Rounding of the printed numbers makes the derived std uncertain, most for the tiny CER z.
        assert "rounding" in m.derivation
    assert ref.metrics["cer_pct"].std_range[1] - ref.metrics["cer_pct"].std_range[0] > (
        0.5 if name.endswith("mid-air") else 0.0)


def test_reference_reproduces_the_papers_z_scores():
    """With the paper's model means, the z-scores come back as Table 3 / 4 print them."""
    for name, table in (("dudley2019-mid-air", {"iki_ms": (342, 0.4268), "cer_pct": (9.93, -0.0029),
                                                 "wpm": (37.6, -0.4013)}),
                        ("dudley2019-surface", {"iki_ms": (306, 0.7046), "cer_pct": (3.88, -0.7911),
                                                "wpm": (40.93, -0.729)})):
        model = pd.DataFrame({"iki_ms": [table["iki_ms"][0]] * 3, "cer": [table["cer_pct"][0] / 100] * 3,
                              "wpm": [table["wpm"][0]] * 3})
        rows = score_against_reference("c", model, REFERENCES[name], BootstrapConfig(n_resamples=100))
        for r in rows:
            assert r.z == pytest.approx(table[r.metric][1], abs=1e-9)
            assert r.users_std_derived and "derived" in r.percentile_method
    # Normal approximation: WPM z = -0.4013 puts the model above ~34 % of users.
    rows = score_against_reference("c", pd.DataFrame({"iki_ms": [342.0], "cer": [0.0993], "wpm": [37.6]}),
                                   REFERENCES["dudley2019-mid-air"], BootstrapConfig(n_resamples=100))
    assert rows_by_metric(type("R", (), {"rows": rows}))["wpm"].percentile == pytest.approx(34.41, abs=0.01)


def test_unknown_reference():
    with pytest.raises(VkbdError, match="built in: dudley2019-mid-air, dudley2019-surface"):
        get_reference("dudley2020")


# ---------------------------------------------------------------- CLI: outputs

def test_cli_outputs_with_users(tmp_path, hand):
    model, users = hand
    out = tmp_path / "out"
    proc = vkbd(model, "--users", users, "-o", out, "--report", out / "report.html", "--bootstrap", 500)  # smoke test
    assert proc.returncode == 0, proc.stderr
    assert "IKI [ms]" in proc.stdout and "CER [%]" in proc.stdout and "WPM" in proc.stdout
    assert "-0.4402" in proc.stdout and "+0.2649" in proc.stdout
    assert "WPM model 50 [" in proc.stdout  # the headline follows the table
    table = pd.read_csv(out / "score.csv")
    assert table["metric"].tolist() == ["iki_ms", "cer_pct", "wpm"]
    assert table.set_index("metric").loc["cer_pct", "z"] == pytest.approx(-1.0)
    assert not table["users_std_derived"].any()
    doc = json.loads((out / "score.json").read_text())
    assert doc["rows"][2]["z"] == pytest.approx(-0.44022, abs=1e-4)
    assert {i["role"] for i in doc["inputs"]} == {"model", "users"}
    assert doc["inputs"][1]["sha256"] and doc["inputs"][1]["n_rows"] == 5
    for name in ("fig-wpm.png", "fig-cer.png", "fig-iki.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="score-table"' in html and "data:image/png;base64," in html and "-0.4402" in html
    assert "src='http" not in html and 'src="http' not in html  # self-contained


def test_cli_reference_marks_derived_everywhere(tmp_path):
    model = write_csv(synth_touches({"m@x/seed0": 320.0}, seed=7, error_rate=0.05), tmp_path / "model.csv")
    out = tmp_path / "out"
    proc = score_cli(model, "--reference", "dudley2019-mid-air", "-o", out, "--report", tmp_path / "r.html",
                "--bootstrap", 200)
    assert proc.returncode == 0, proc.stderr
    assert "84.35†" in proc.stdout and "derived" in proc.stdout
    table = pd.read_csv(out / "score.csv")
    assert table["users_std_derived"].all() and table["users_source"].eq("dudley2019-mid-air").all()
    assert table["note"].str.contains("std derived").all()
    assert table.set_index("metric").loc["iki_ms", "users_mean"] == 306
    doc = json.loads((out / "score.json").read_text())
    assert doc["references"][0]["metrics"]["wpm"]["users_std_derived"] is True
    assert "derived" in doc["derived_note"]
    html = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "84.35†" in html and "derived, not published" in html
    assert (out / "fig-touches-mid-air.png").exists()  # model has coordinates


def test_cli_by_condition(tmp_path):
    model = pd.concat([synth_touches({"m": 330.0}, condition="mid-air", seed=1),
                       synth_touches({"m": 280.0}, condition="surface", seed=2)])
    users = pd.concat([synth_touches({f"u{i}": 300.0 + 10 * i for i in range(4)}, condition="mid-air", seed=3),
                       synth_touches({f"u{i}": 240.0 + 10 * i for i in range(4)}, condition="surface", seed=4)])
    m, u = write_csv(model, tmp_path / "m.csv"), write_csv(users, tmp_path / "u.csv")
    assert_user_error(score_cli(m, "--users", u), "mixed conditions", "mid-air (", "surface (", "--by condition")
    res = run_score(ScoreConfig(model_traces=m, users=u, by="condition", figures=False))
    assert [r.condition for r in res.rows] == ["mid-air"] * 3 + ["surface"] * 3
    iki = {r.condition: r for r in res.rows if r.metric == "iki_ms"}
    assert iki["mid-air"].users_mean == pytest.approx(315, abs=15) and iki["surface"].users_mean < 280
    refs = run_score(ScoreConfig(model_traces=m, references=["dudley2019-mid-air", "dudley2019-surface"],
                                 by="condition", figures=False))
    assert {(r.condition, r.users_source) for r in refs.rows} == {("mid-air", "dudley2019-mid-air"),
                                                                  ("surface", "dudley2019-surface")}


# ---------------------------------------------------------------- CLI: bad input, nothing written

def test_cli_missing_columns_named_and_nothing_written(tmp_path):
    bad = write_csv(pd.DataFrame({"Participant": ["a"], "stimulus": ["hi"], "text": ["hi"]}), tmp_path / "u.csv")
    model = write_csv(HAND_MODEL, tmp_path / "m.csv")
    out = tmp_path / "out"
    proc = score_cli(model, "--users", bad, "-o", out, "--report", tmp_path / "r.html")
    assert_user_error(proc, "u.csv: user data match neither form of docs/traces.md", "found columns: Participant, stimulus, text",
                      "missing: participant, transcribed, duration_ms or wpm", "--map participant=Participant")
    assert not out.exists() and not (tmp_path / "r.html").exists()


def test_cli_empty_and_header_only(tmp_path):
    model = write_csv(HAND_MODEL, tmp_path / "m.csv")
    (tmp_path / "empty.csv").write_text("")
    assert_user_error(score_cli(model, "--users", tmp_path / "empty.csv"), "empty.csv: user data file is empty")
    (tmp_path / "head.csv").write_text("participant,stimulus,transcribed,duration_ms\n")
    assert_user_error(score_cli(model, "--users", tmp_path / "head.csv"), "head.csv: user data file has a header but no rows")
    assert_user_error(score_cli(tmp_path / "nope.csv", "--users", tmp_path / "head.csv"), "nope.csv: model traces file not found")


def test_cli_non_numeric_names_row_and_column(tmp_path):
    df = HAND_PHRASES.astype(str)
    df.loc[3, "duration_ms"] = "fast"
    users = write_csv(df, tmp_path / "u.csv")
    proc = score_cli(write_csv(HAND_MODEL, tmp_path / "m.csv"), "--users", users, "-o", tmp_path / "o")
    assert_user_error(proc, "u.csv: row 5: column duration_ms is not a finite number (got 'fast')")
    assert not (tmp_path / "o").exists()
    t = per_touch_hand().astype(str)
    t.loc[4, "t_ms"] = "1O0"
    proc = score_cli(write_csv(t, tmp_path / "t.csv"), "--reference", "dudley2019-mid-air")
    assert_user_error(proc, "t.csv: row 6: column t_ms is not a finite number (got '1O0')")


def test_cli_mapped_column_error_names_the_original(tmp_path):
    log = pd.DataFrame({"PID": ["a", "b"], "S": ["hello", "hello"], "T": ["hello", "hello"], "D": ["1000", "x"]})
    path = write_csv(log, tmp_path / "log.csv")
    proc = score_cli(write_csv(HAND_MODEL, tmp_path / "m.csv"), "--users", path, "--map", "participant=PID",
                "--map", "stimulus=S", "--map", "transcribed=T", "--map", "duration_ms=D")
    assert_user_error(proc, "row 3: column duration_ms (mapped from D) is not a finite number (got 'x')")
    proc = score_cli(tmp_path / "m.csv", "--users", path, "--map", "participant=PIDX")
    assert_user_error(proc, "has no column 'PIDX'", "did you mean 'PID'")


def test_cli_participants_without_usable_phrases_are_skipped(tmp_path):
    df = pd.concat([HAND_PHRASES, pd.DataFrame([("p4", "abcdefghijk", "", 1000.0, math.nan),
                                                ("p5", "abcdefghijk", "a", 0.0, math.nan)],
                                               columns=HAND_PHRASES.columns)])
    users = write_csv(df, tmp_path / "u.csv")
    out = tmp_path / "out"
    proc = score_cli(write_csv(HAND_MODEL, tmp_path / "m.csv"), "--users", users, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "vkbd: warning:" in proc.stderr and "skipped 2 participants with no usable phrases: p4, p5" in proc.stderr
    assert "1 of 7 phrases (1 rows) have zero or negative durations; left out (first: row 8: duration_ms is 0 ms" \
        in proc.stderr and "1 of 6 phrases are unusable" in proc.stderr
    doc = json.loads((out / "score.json").read_text())
    assert doc["inputs"][1]["skipped_participants"] == ["p4", "p5"]
    assert doc["rows"][2]["n_participants"] == 3 and doc["rows"][2]["z"] == pytest.approx(-0.44022, abs=1e-4)


def test_cli_option_errors(tmp_path, hand):
    model, users = hand
    assert_user_error(score_cli(model), "--users USERS.csv, or --reference NAME")
    assert_user_error(score_cli(model, "--users", users, "--reference", "dudley2019-surface"), "exclude each other")
    r = score_cli(model, "--users", users, "--users-format", "tsv")
    assert_user_error(r, "--users-format: Input should be 'auto' or 'keystrokes'")
    assert "users_format" not in r.stderr
    assert_user_error(score_cli(model, "--reference", "dudley"), "unknown reference")
    assert_user_error(score_cli(model, "--users", users, "--by", "stimulus"), "--by 'stimulus'")
    assert_user_error(score_cli(model, "--users", users, "--by", "condition"), "no condition column")
    assert_user_error(score_cli(model, "--users", users, "--report", tmp_path / "r.txt"), "ending in .html")
    (tmp_path / "file").write_text("x")
    assert_user_error(score_cli(model, "--users", users, "-o", tmp_path / "file"), "is not a directory")


def test_cli_per_touch_errors(tmp_path):
    t = per_touch_hand()
    t.loc[1, "touch_index"] = 2  # duplicate touch index in phrase 0
    assert_user_error(score_cli(write_csv(t, tmp_path / "a.csv"), "--reference", "dudley2019-mid-air"),
                      "touch_index 2 appears twice in phrase 0 of participant p")
    t = per_touch_hand()
    t.loc[0, "key"] = "xy"
    assert_user_error(score_cli(write_csv(t, tmp_path / "b.csv"), "--reference", "dudley2019-mid-air"),
                      "b.csv: row 2: column key: 'xy' is not a key label")
    t = per_touch_hand()
    t.loc[2, "stimulus"] = "abd"
    assert_user_error(score_cli(write_csv(t, tmp_path / "c.csv"), "--reference", "dudley2019-mid-air"),
                      "phrase 0 of participant p (repeat 0) has more than one stimulus")
    t = per_touch_hand()
    t.loc[2, "t_ms"] = 700.0  # touch 1 after touch 2 (600 ms)
    assert_user_error(score_cli(write_csv(t, tmp_path / "d.csv"), "--reference",
                                  "dudley2019-mid-air"), "d.csv: row 2: t_ms goes back in time (700 -> 600 ms)")


# ---------------------------------------------------------------- figures, Parquet

def test_ellipse_covers_half_of_the_points():
    from vkbd.score.figures import ellipse_params

    rng = np.random.default_rng(0)
    cov = np.array([[4e-5, 1.5e-5], [1.5e-5, 1e-5]])
    pts = rng.multivariate_normal([0.01, -0.02], cov, size=20000)
    c, w, h, angle = ellipse_params(pts)
    assert c == pytest.approx([0.01, -0.02], abs=2e-4) and w > h
    a = math.radians(angle)
    d = pts - c
    u = d @ np.array([math.cos(a), math.sin(a)])
    v = d @ np.array([-math.sin(a), math.cos(a)])
    inside = (u / (w / 2)) ** 2 + (v / (h / 2)) ** 2 <= 1.0
    assert inside.mean() == pytest.approx(0.5, abs=0.015)
    assert ellipse_params(pts[:2]) is None


def test_figures_model_only_ellipses_when_users_lack_coordinates(tmp_path):
    model = write_csv(synth_touches({"m": 320.0}, seed=8), tmp_path / "m.csv")
    users = synth_touches({"a": 280.0, "b": 300.0}, seed=9).drop(columns=["x_m", "y_m"])
    res = run_score(ScoreConfig(model_traces=model, users=write_csv(users, tmp_path / "u.csv")))
    assert set(res.figures) == {"fig-wpm.png", "fig-cer.png", "fig-iki.png", "fig-touches-mid-air.png"}
    assert "model only: the user data has no coordinates" in res.figures["fig-touches-mid-air.png"][0]
    assert all(png[:4] == b"\x89PNG" for _, png in res.figures.values())


def test_parquet_user_data(tmp_path):
    pq = tmp_path / "users.parquet"
    HAND_PHRASES.to_parquet(pq, index=False)
    res = run_score(ScoreConfig(model_traces=write_csv(HAND_MODEL, tmp_path / "m.csv"), users=pq, figures=False))
    assert rows_by_metric(res)["wpm"].z == pytest.approx(-0.44022, abs=1e-4)
    assert res.inputs[1].n_rows == 5


# ---------------------------------------------------------------- keystroke logs, conditions, plausibility

KEYSTROKE_HEADER = ["PARTICIPANT_ID", "TEST_SECTION_ID", "SENTENCE", "USER_INPUT", "KEYSTROKE_ID", "PRESS_TIME",
                    "RELEASE_TIME", "LETTER", "KEYCODE"]


def keystroke_log(path: Path) -> Path:
    """A log in the 136M-keystrokes layout: tabs, no quoting, unbalanced quotes, BKSP and SHIFT rows."""
    rows = []
    s1, s2, s3 = 'it\'s "ok', "no way", "hello"
    keys1 = [("i", 0), ("t", 200), ("'", 400), ("s", 600), (" ", 800), ("SHIFT", 1000), ('"', 1100), ("o", 1300),
             ("x", 1500), ("BKSP", 1700), ("k", 1900)]
    for k, t in keys1:
        rows.append(["1", "10", s1, s1, "0", str(1_476_000_000_000 + t), str(1_476_000_000_080 + t), k,
                     "8" if k == "BKSP" else "16" if k == "SHIFT" else "65"])
    for i, k in enumerate("no wat"):
        rows.append(["1", "11", s2, "no wat", "0", str(2000 + 250 * i), str(2050 + 250 * i), k, "65"])
    for i, k in enumerate("hello"):
        rows.append(["2", "20", s3, s3, "0", str(100 * i), str(100 * i + 40), k, "65"])
    path.write_text("\n".join("\t".join(r) for r in [KEYSTROKE_HEADER] + rows) + "\n", encoding="utf-8")
    return path


def test_keystroke_log_metrics(tmp_path):
    ds = read_dataset(keystroke_log(tmp_path / "log.txt"), "users", form="keystrokes")
    p = ds.phrases.set_index("phrase_id")
    assert p.loc[10, "stimulus"] == 'it\'s "ok' and p.loc[10, "typed"] == 'it\'s "ok'
    assert p.loc[10, "wpm"] == pytest.approx(7 / 1.9 * 60 / 5)  # (|T| - 1) / S * 60 / 5, first to last press
    assert p.loc[10, "iki_ms"] == pytest.approx(190.0)
    assert p.loc[10, "backspace_share"] == pytest.approx(1 / 11)
    assert p.loc[10, "cer"] == 0.0
    assert p.loc[11, "cer"] == pytest.approx(1 / 6) and p.loc[11, "wpm"] == pytest.approx(48.0)
    assert p.loc[20, "wpm"] == pytest.approx(120.0) and p.loc[20, "backspace_share"] == 0.0
    res = run_score(ScoreConfig(model_traces=write_csv(HAND_MODEL, tmp_path / "m.csv"), users=tmp_path / "log.txt",
                                users_format="keystrokes", figures=False))
    r = rows_by_metric(res)
    # the layout has no '"': section 10 is left out (said, with its rows), as the model could not type it
    assert any("1 of 3 phrases (11 rows) have characters the layout 'dudley2019-hex-fingertip' lacks; left out (first: "
               "row 2: stimulus 'it\\'s \"ok' has '\"'" in w for w in res.warnings), res.warnings
    assert r["wpm"].users_mean == pytest.approx((48 + 120) / 2)  # participant means first
    assert r["iki_ms"].users_mean == pytest.approx((250 + 100) / 2)
    assert res.inputs[1].form == "keystrokes"
    assert_user_error(score_cli(tmp_path / "m.csv", "--users", tmp_path / "log.txt"), "--users-format keystrokes")


def test_keystroke_log_with_own_column_names(tmp_path):
    log = keystroke_log(tmp_path / "log.txt")
    renamed = {"PARTICIPANT_ID": "who", "TEST_SECTION_ID": "section", "PRESS_TIME": "down"}
    text = log.read_text().splitlines()
    text[0] = "\t".join(renamed.get(c, c) for c in KEYSTROKE_HEADER)
    log.write_text("\n".join(text) + "\n")
    with pytest.raises(VkbdError, match="missing: participant, phrase_id, press_ms"):
        read_dataset(log, "users", form="keystrokes")
    mapping = parse_map(["participant=who", "phrase_id=section", "press_ms=down"])
    ds = read_dataset(log, "users", mapping, form="keystrokes")
    assert len(ds.phrases) == 3
    r = score_cli(tmp_path / "nope.csv", "--users", log, "--users-format", "keystrokes")
    assert_user_error(r, "nope.csv")


def test_users_without_a_condition_are_labelled_not_given_the_models(tmp_path):
    model = write_csv(synth_touches({"m": 300.0}, condition="mid-air", seed=1), tmp_path / "m.csv")
    users = write_csv(synth_touches({f"u{i}": 280.0 + 10 * i for i in range(3)}, seed=2).drop(columns=["condition"]),
                      tmp_path / "u.csv")
    res = run_score(ScoreConfig(model_traces=model, users=users, figures=False))
    assert {r.users_source for r in res.rows} == {"users (no condition)"}
    assert any("has no condition" in w and "--users-condition" in w for w in res.warnings)
    res = run_score(ScoreConfig(model_traces=model, users=users, users_condition="desk", figures=False))
    assert {r.users_source for r in res.rows} == {"users (desk)"}
    res = run_score(ScoreConfig(model_traces=model, users=users, users_condition="mid-air", by="condition",
                                figures=False))
    assert {r.users_source for r in res.rows} == {"users"}


def test_implausible_user_values_are_warned(tmp_path):
    df = pd.DataFrame({"participant": ["a", "b", "c"], "stimulus": ["hello there"] * 3,
                       "transcribed": ["hello there"] * 3, "duration_ms": ["1e-6", "3000", "2500"]})
    res = run_score(ScoreConfig(model_traces=write_csv(HAND_MODEL, tmp_path / "m.csv"),
                                users=write_csv(df, tmp_path / "u.csv"), figures=False))
    text = " ".join(res.warnings)
    assert "implausible" in text and "WPM above 250" in text and "shorter than 50 ms" in text


def test_semicolon_separated_user_data_with_decimal_commas(tmp_path):
    df = pd.DataFrame({"participant": ["a", "b"], "stimulus": ["hello", "hello"], "transcribed": ["hello", "hellp"],
                       "duration_ms": [1000.5, 2000.25]})
    path = tmp_path / "eu.csv"
    df.to_csv(path, sep=";", decimal=",", index=False)
    assert "1000,5" in path.read_text()
    ds = read_dataset(path, "users")
    assert ds.phrases["duration_ms"].tolist() == [1000.5, 2000.25]


def test_score_uses_the_recorded_layout_and_records_its_inputs(tmp_path):
    from vkbd import provenance
    from vkbd.files import sha256_of

    compact = REPO / "layouts/compact-hex20.json"
    t = provenance.stamp(synth_touches({"m": 300.0}, seed=1), dict(
        layout="compact-hex20", layout_sha256=sha256_of(compact), layout_file=str(compact), policy="p@00000000",
        arm_id="0" * 12, seed=4, vkbd_version="0", command="vkbd simulate"))
    model = write_csv(t, tmp_path / "m.csv")
    users = write_csv(synth_touches({f"u{i}": 280.0 + 10 * i for i in range(3)}, seed=2), tmp_path / "u.csv")
    res = run_score(ScoreConfig(model_traces=model, users=users, figures=False))
    assert res.layout_sha256 == sha256_of(compact) and res.layout.name == "compact-hex20"
    assert res.inputs[0].made_from["layout"] == "compact-hex20" and res.inputs[0].made_from["seed"] == "4"
    r = score_cli(model, "--users", users, "--layout", REPO / "layouts/dudley2019-hex.json")
    assert_user_error(r, "is not the layout", "compact-hex20")
    out = tmp_path / "o"
    r = score_cli(model, "--users", users, "-o", out, "--bootstrap", 100)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "score.json").read_text())
    assert doc["layout"]["sha256"] == sha256_of(compact)
    assert doc["inputs"][0]["made_from"]["layout_sha256"] == sha256_of(compact)
    assert_user_error(score_cli(model, "--users", users, "--report", users), "is an input")


def test_per_key_table_and_headline_hand_computed():
    from vkbd.layout import default_layout
    from vkbd.score.keys import headline, per_key_table, stalled_phrases, users_ci

    lay = default_layout()
    a, b = lay.key("a"), lay.key("b")
    touches = pd.DataFrame({
        "target": ["a", "a", "a", "b"], "key": ["a", "a", "s", "b"],
        "x_m": [a.x + 0.001, a.x + 0.003, a.x + 0.002, b.x], "y_m": [a.y, a.y, a.y + 0.003, b.y - 0.001]})
    keys = per_key_table(touches, lay).set_index("key")
    assert keys.index.tolist() == ["a", "b"]  # most errors first
    ka = keys.loc["a"]
    assert (ka.touches, ka.errors, ka.confused_with) == (3, 1, "s ×1")
    assert ka.error_rate == pytest.approx(1 / 3)
    assert (ka.offset_x_mm, ka.offset_y_mm) == pytest.approx((2.0, 1.0))
    assert (ka.sd_x_mm, ka.sd_y_mm) == pytest.approx((1.0, math.sqrt(3.0)))
    assert keys.loc["b"].errors == 0 and math.isnan(keys.loc["b"].sd_x_mm)
    phrases = pd.DataFrame({"participant": ["m", "m"], "phrase_id": [0, 1], "repeat": [0, 0],
                            "stimulus": ["ab", "cd"], "typed": ["ab", "c"], "timeouts": [0, 1], "iki_ms": [200, 3100]})
    assert stalled_phrases(phrases)["phrase_id"].tolist() == [1]
    lo, hi = users_ci(40.0, 10.0, 25)
    assert (lo, hi) == pytest.approx((40 - 1.96 * 2, 40 + 1.96 * 2), abs=1e-3)
    row = type("R", (), dict(condition="mid-air", label="WPM", model_mean=37.0, model_ci_low=36.0,
                             model_ci_high=38.0, users_source="users", users_mean=40.0, users_std=10.0,
                             n_participants=25, z=-0.3))()
    text = headline([row], per_key_table(touches, lay), 1, 2)
    assert "WPM model 37 [36, 38] vs users 40 [36.1, 43.9] (25 participants, z = -0.30)" in text
    assert "'a' (1 of 1 errors, mostly hit as 's')" in text and "1 of 2 model phrases stalled" in text


def test_per_key_table_by_condition():
    from vkbd.layout import default_layout
    from vkbd.score.keys import per_key_table

    lay = default_layout()
    a = lay.key("a")
    touches = pd.DataFrame({"condition": ["mid-air", "surface", "surface"], "target": ["a", "a", "a"],
                            "key": ["a", "s", "a"], "x_m": [a.x] * 3, "y_m": [a.y] * 3})
    t = per_key_table(touches, lay)
    assert t[["condition", "key", "touches", "errors"]].values.tolist() == [["mid-air", "a", 1, 0],
                                                                            ["surface", "a", 2, 1]]


def test_truncated_traces_are_rejected_as_decode_rejects_them(tmp_path):
    path = write_csv(synth_touches({"m": 300.0}, seed=1), tmp_path / "m.csv")
    data = path.read_bytes()
    (tmp_path / "cut.csv").write_bytes(data[:-7])
    with pytest.raises(VkbdError, match="truncated"):
        read_dataset(tmp_path / "cut.csv", "model")
    lines = data.decode().splitlines()
    lines[5] = ",".join(lines[5].split(",")[:12])  # lost its last cell (hand), kept a line end
    (tmp_path / "short.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(VkbdError, match="row 6: column hand is empty"):
        read_dataset(tmp_path / "short.csv", "model")


# ---------------------------------------------------------------- one set of rules for every reader

def test_every_reader_leaves_out_broken_user_phrases_and_says_how_many(tmp_path):
    """Negative times, times out of order, zero or negative durations, characters the layout lacks: user
    phrases that break a rule are left out with one warning per rule naming the count and the first row."""
    from vkbd.layout import load_layout

    lay = load_layout(REPO / "layouts/dudley2019-hex.json")
    # keystroke log: section 11 has negative presses, section 20 goes back in time
    log = keystroke_log(tmp_path / "log.txt")
    lines = log.read_text().splitlines()
    for n in range(12, 18):  # section 11's six rows (header is line 0)
        f = lines[n].split("\t")
        f[5] = str(int(f[5]) - 5000)
        lines[n] = "\t".join(f)
    f = lines[19].split("\t")
    f[5] = "900"  # the second press of section 20 after the third
    lines[19] = "\t".join(f)
    log.write_text("\n".join(lines) + "\n")
    ds = read_dataset(log, "users", form="keystrokes")
    text = "\n".join(ds.warnings)
    assert "1 of 3 phrases (6 rows) have negative times; left out (first: row 13: press_ms -3000 ms is negative " \
           "in phrase 11 of participant 1)" in text, text
    assert "1 of 3 phrases (5 rows) have times out of order; left out (first: row 21: press_ms goes back in time " \
           "(900 -> 200 ms) in phrase 20 of participant 2)" in text, text
    assert ds.n_invalid_phrases == 2 and ds.skipped_participants == ["2"] and ds.phrases.phrase_id.tolist() == [10]
    with pytest.raises(VkbdError, match="no valid phrases: .* have characters the layout 'dudley2019-hex' lacks"):
        read_dataset(log, "users", form="keystrokes", layout=lay)
    # per-touch user data: the same out-of-order rule, with the file's own (mapped) column name
    t = per_touch_hand().rename(columns={"t_ms": "time"})
    t.loc[2, "time"] = 700.0
    ds = read_dataset(write_csv(t, tmp_path / "t.csv"), "users", parse_map(["t_ms=time"]))
    assert len(ds.phrases) == 1 and ds.n_invalid_phrases == 1
    assert "1 of 2 phrases (3 rows) have times out of order; left out (first: row 2: t_ms (mapped from time) goes " \
           "back in time (700 -> 600 ms)" in ds.warnings[0]
    assert set(ds.intervals.phrase_id) == {1} and set(ds.touches.phrase_id) == {1}  # its touches go too
    # per-phrase user data: negative and zero durations
    df = HAND_PHRASES.copy()
    df.loc[0, "duration_ms"] = -4000.0
    df.loc[3, "duration_ms"] = 0.0
    ds = read_dataset(write_csv(df, tmp_path / "u.csv"), "users")
    assert "2 of 5 phrases (2 rows) have zero or negative durations; left out (first: row 2: duration_ms is " \
           "-4000 ms in phrase 0 of participant p1)" in ds.warnings[0]
    assert ds.skipped_participants == [] and len(ds.phrases) == 3
    # all of them broken: refused, in one line
    df["duration_ms"] = -1.0
    with pytest.raises(VkbdError, match=r"u.csv: no valid phrases: 5 of 5 phrases \(5 rows\) have zero"):
        read_dataset(write_csv(df, tmp_path / "u.csv"), "users")


def test_model_traces_that_break_a_rule_are_refused(tmp_path):
    t = per_touch_hand()
    t["t_ms"] -= 100.0
    assert_user_error(score_cli(write_csv(t, tmp_path / "m.csv"), "--reference", "dudley2019-mid-air"),
                      "m.csv: row 3: t_ms -100 ms is negative in phrase 0 of participant p; 2 of 2 phrases (6 rows) "
                      "have negative times")
    t = per_touch_hand()
    t["stimulus"] = t["stimulus"].replace({"hi": "h,i"})
    assert_user_error(score_cli(write_csv(t, tmp_path / "m2.csv"), "--reference", "dudley2019-mid-air"),
                      "m2.csv: row 5: stimulus 'h,i' has ',' in phrase 1 of participant p; 1 of 2 phrases (3 rows) "
                      "have characters the layout 'dudley2019-hex-fingertip' lacks")
