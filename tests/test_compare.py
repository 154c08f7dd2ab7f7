"""`vkbd compare`: the paired bootstrap, phrase selection, input errors, and real runs on dask.

The default-suite run types 2-character phrases with the shipped mid-air policy (an untrained one would
run every character to the time limit): it checks pairing, outputs and provenance, not typing quality.
"""

import json

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT, assert_user_error, run_cli_in_process
from vkbd.compare.bootstrap import bootstrap_difference
from vkbd.compare.plan import Keyboard, keyboard_labels, select_phrases
from vkbd.errors import VkbdError
from vkbd.layout import load_layout

LAYOUT = ROOT / "layouts" / "dudley2019-hex.json"
OUTPUTS = {"phrases.csv", "summary.csv", "keys.csv", "compare.json", "report.html"}


@pytest.fixture
def vkbd(capsys, monkeypatch):
    return lambda *args: run_cli_in_process(capsys, monkeypatch, *args)


def _phrases(tmp_path, *lines, name="phrases.txt"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def _layout_copy(tmp_path, name: str, **resize) -> "Path":
    """The default layout (optionally resized) as a new file, under a new layout name."""
    lay = load_layout(LAYOUT).resized(**resize).model_copy(update=dict(name=name))
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(lay.model_dump(mode="json", exclude={"rows"})))
    return path


# ---- the paired bootstrap ----------------------------------------------------------------------------------
def test_bootstrap_identical_keyboards_give_exactly_zero():
    a = np.random.default_rng(1).normal(30, 8, 50)
    assert bootstrap_difference(a, a) == (0.0, 0.0, 0.0)


def test_bootstrap_pairing_removes_the_phrase_effect():
    rng = np.random.default_rng(2)
    phrase = rng.normal(30, 8, 80)  # what a phrase does to any keyboard
    a, b = phrase + rng.normal(0, 1, 80), phrase + 2.0 + rng.normal(0, 1, 80)
    d, lo, hi = bootstrap_difference(a, b)
    _, ulo, uhi = bootstrap_difference(a, b, paired=False)
    assert d == pytest.approx(b.mean() - a.mean()) and lo < d < hi and lo > 0  # +2 found
    assert ulo < 0 < uhi  # drowned in phrase-to-phrase noise without pairing
    assert (hi - lo) < 0.5 * (uhi - ulo)
    assert bootstrap_difference(a, b, seed=5) == bootstrap_difference(a, b, seed=5)


def test_bootstrap_ratio_form_is_a_rate_difference():
    errors_a, touches_a = np.array([1, 0, 2, 1.0]), np.array([4, 3, 5, 4.0])
    errors_b, touches_b = np.array([2, 1, 3, 2.0]), np.array([4, 3, 5, 4.0])
    d, lo, hi = bootstrap_difference(errors_a, errors_b, touches_a, touches_b)
    assert d == pytest.approx(8 / 16 - 4 / 16) and lo <= d <= hi
    assert all(np.isnan(bootstrap_difference([], [])))


# ---- phrases and keyboards ---------------------------------------------------------------------------------
def test_phrases_not_every_keyboard_can_type_are_listed_with_the_reason(tmp_path):
    base = load_layout(LAYOUT)
    no_q = base.model_copy(update=dict(name="no-q", keys=[k for k in base.keys if k.label != "q"]))
    kbs = [Keyboard("A", LAYOUT, base), Keyboard("B", LAYOUT, no_q)]
    path = _phrases(tmp_path, "the cat", "", "quiet", "héllo", "sat")
    compared, lines, excluded, notes = select_phrases(path, kbs, lowercase=False)
    assert compared == {0: "the cat", 3: "sat"} and lines == {0: 1, 3: 5}  # ids: non-blank lines
    assert [(e["line"], e["reason"]) for e in excluded] == [(3, "B cannot type 'q'"),
                                                           (4, "A cannot type 'é'; B cannot type 'é'")]
    assert len(notes) == 1 and "A also has 'q'" in notes[0] and "2 phrase(s)" in notes[0]
    assert "per-key error rates of the 30 keys they share" in notes[0]
    with pytest.raises(VkbdError, match="no keyboard can type any of its 1 phrase"):
        select_phrases(_phrases(tmp_path, "héllo", name="x.txt"), kbs, lowercase=False)
    with pytest.raises(VkbdError, match=r"no phrase that every keyboard can type \(phrases each can type: A 1, B 0\)"):
        select_phrases(_phrases(tmp_path, "quiet", name="y.txt"), kbs, lowercase=False)
    with pytest.raises(VkbdError, match="the file is empty"):
        select_phrases(_phrases(tmp_path, "", name="z.txt"), kbs, lowercase=False)


def test_keyboard_labels_are_unique():
    base = load_layout(LAYOUT)
    other = base.model_copy(update=dict(name="other"))
    p = ROOT / "a" / "kb.json"
    assert keyboard_labels([(LAYOUT, base), (p, other)]) == ["dudley2019-hex", "other"]
    assert keyboard_labels([(LAYOUT, base), (p, base)]) == ["dudley2019-hex", "kb"]
    assert keyboard_labels([(p, base), (p, base)]) == ["kb#1", "kb#2"]


# ---- bad input: one line, exit 2, nothing written ----------------------------------------------------------
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, random_policy, vkbd):
    out = tmp_path / "out"
    phrases = _phrases(tmp_path, "ab")
    broken = _layout_copy(tmp_path, "broken")
    doc = json.loads(broken.read_text())
    doc["keys"][0]["size_m"] = -0.01
    broken.write_text(json.dumps(doc))
    proc = vkbd("compare", LAYOUT, broken, phrases, "-o", out)
    assert_user_error(proc, f"{broken}: keys[0] (key 'q'): size_m must be positive")
    assert len(proc.stderr.strip().splitlines()) == 1
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, _phrases(tmp_path, "ÄÖ", name="de.txt"), "-o", out),
                      "no keyboard can type any of its 1 phrase(s)")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, phrases, "--condition", "surface", "--policy", random_policy,
                           "-o", out), "trained for condition 'mid-air', not 'surface'")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, phrases, "--condition", "both", "--policy", random_policy,
                           "--policy", random_policy, "-o", out), "a second policy for condition 'mid-air'")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, phrases, "--condition", "sideways", "-o", out),
                      "unknown condition 'sideways'")
    assert_user_error(vkbd("compare", LAYOUT, phrases, "-o", out), "at least two layouts")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, LAYOUT, "-o", out), "the last argument is the phrases file")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, phrases, "-o", phrases), "-o", "is an input")
    assert_user_error(vkbd("compare", LAYOUT, LAYOUT, phrases, "--repeats", "0", "-o", out), "--repeats")
    assert not out.exists()


# ---- real runs ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def self_comparison(tmp_path_factory):
    """The default keyboard against a copy of itself (2 repeats, 2 tasks per keyboard, 2 workers); one of
    the five phrases ('Ce': no shift key) neither keyboard can type."""
    from conftest import run_cli

    d = tmp_path_factory.mktemp("compare-self")
    copy = _layout_copy(d, "copy")
    phrases = _phrases(d, "ab", "hi", "Ce", "ok", "ne")
    out = d / "out"
    proc = run_cli("compare", LAYOUT, copy, phrases, "--repeats", "2", "--workers", "2",
                   "--shard-size", "2", "--bootstrap", "500", "-o", out, timeout=900)
    return proc, out, phrases, copy


def test_a_keyboard_against_itself_differs_in_nothing(self_comparison):
    proc, out, _, _ = self_comparison
    assert proc.returncode == 0, proc.stderr
    assert "on 2 worker(s)" in proc.stderr and "not compared: 1 phrase(s)" in proc.stderr
    assert {f.name for f in out.iterdir()} == OUTPUTS
    s = pd.read_csv(out / "summary.csv")
    assert list(s.metric) == ["wpm", "cer_pt", "iki_ms", "stalled_pt"] and set(s.keyboard) == {"copy"}
    finite = s[np.isfinite(s.ci_low)]
    assert "cer_pt" in set(finite.metric) and (finite.n_phrases == 4).all()
    assert ((finite.ci_low <= 0) & (finite.ci_high >= 0)).all()  # every difference's interval contains 0
    assert (s.finding.isin(["no difference", "n/a"])).all()
    keys = pd.read_csv(out / "keys.csv")
    k = keys[np.isfinite(keys.ci_low)]
    assert len(k) and ((k.ci_low <= 0) & (k.ci_high >= 0)).all()
    verdict = [line for line in proc.stdout.splitlines() if line.startswith("copy vs dudley2019-hex, mid-air:")]
    assert len(verdict) == 1 and verdict[0].endswith("no difference found (4 phrases)")


def test_per_phrase_results_are_paired_and_carry_provenance(self_comparison):
    from vkbd.files import sha256_of
    from vkbd.policy.io import WEIGHTS

    proc, out, phrases, copy = self_comparison
    df = pd.read_csv(out / "phrases.csv", keep_default_na=False, na_values=[""])
    assert len(df) == 2 * 4 * 2 and sorted(df.phrase_id.unique()) == [0, 1, 3, 4]  # 'Ce' (id 2) not compared
    a = df[df.keyboard == "dudley2019-hex"].set_index(["phrase_id", "repeat"])
    b = df[df.keyboard == "copy"].set_index(["phrase_id", "repeat"])
    assert a.index.equals(b.index) and (a.typed == b.typed).all()  # same noise streams, same keyboard: same typing
    assert (b.d_cer == 0).all() and a.d_cer.isna().all()
    assert set(b.layout_sha256) == {sha256_of(copy)} and set(a.layout_sha256) == {sha256_of(LAYOUT)}
    assert set(df.policy) == {f"mid-air@{sha256_of(ROOT / 'policies' / 'mid-air' / WEIGHTS)[:8]}"}
    assert set(df.seed) == {0} and df.command.str.startswith("vkbd compare ").all()
    doc = json.loads((out / "compare.json").read_text())
    assert [e["line"] for e in doc["excluded_phrases"]] == [3] and "cannot type 'C'" in doc["excluded_phrases"][0]["reason"]
    assert [k["label"] for k in doc["keyboards"]] == ["dudley2019-hex", "copy"] and doc["verdicts"]


def test_a_phrase_types_as_in_vkbd_simulate(self_comparison):
    """Phrase ids and seeds are those of `vkbd simulate`: the comparison's rows are that command's rows."""
    from vkbd.simulate.engine import SimConfig, simulate

    _, out, _, _ = self_comparison
    df = pd.read_csv(out / "phrases.csv", keep_default_na=False, na_values=[""])
    _, direct = simulate(load_layout(LAYOUT), ["ab", "hi"], ROOT / "policies" / "mid-air",
                         SimConfig(condition="mid-air", repeats=2, seed=0, workers=1))
    got = df[(df.keyboard == "dudley2019-hex") & df.phrase_id.isin([0, 1])].sort_values(["repeat", "phrase_id"])
    assert list(got.typed.fillna("")) == list(direct.typed)
    assert np.allclose(got.cer, direct.cer)


# ---- the report in a real headless browser -----------------------------------------------------------------
def _browser():
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    import test_score_browser as b

    if b.CHROMIUM is None:
        pytest.skip("headless chromium not installed (apt-get install chromium)")
    return b


@pytest.mark.browser
def test_report_renders_and_fits_1200_px_in_chromium(self_comparison, tmp_path):
    import re

    b = _browser()
    page = (self_comparison[1] / "report.html").resolve().as_uri()
    proc = b.chromium("--window-size=1200,900", "--dump-dom", page)
    assert proc.returncode == 0, proc.stderr[-2000:]
    attrs = dict(re.findall(r'(data-[a-z-]+)="(\d+)"', re.search(r"<body[^>]*>", proc.stdout).group(0)))
    assert int(attrs["data-client-width"]) <= 1200
    assert int(attrs["data-scroll-width"]) <= int(attrs["data-client-width"]), attrs  # no horizontal scroll bar
    assert attrs["data-clipped-tables"] == "0", attrs  # and no table cut off inside its box
    assert attrs["data-summary-rows"] == "4" and attrs["data-verdicts"] == "1"
    assert int(attrs["data-figures"]) == 2 and attrs["data-figures-decoded"] == "2"  # set once the PNGs decoded
    for table_id in ("summary-table", "keys-table", "excluded-table", "keyboards-table"):
        assert f"id=\"{table_id}\"" in proc.stdout, table_id
    shot = tmp_path / "shot.png"
    proc = b.chromium(f"--screenshot={shot}", "--window-size=1200,900", page)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[:2] == (900, 1200)
    assert (img[..., :3] < 0.5).mean() > 0.005  # text and tables, not a white page
    right = img[:, -40:-16, :3]  # the right margin (left of the vertical scroll bar) stays page background
    assert (right > 0.9).all(axis=-1).mean() > 0.99


# ---- the acceptance comparison (shipped policy, 100 phrases) -----------------------------------------------
@pytest.mark.slow
def test_smaller_keyboard_is_worse_in_cer_on_the_surface(shared, tmp_path):
    """The default keyboard against itself scaled by 0.6 on the first 100 phrases of MacKenzie &
    Soukoreff's set: the smaller one has the higher CER, with a paired interval that excludes 0."""
    from conftest import run_cli

    phrases = tmp_path / "phrases100.txt"
    phrases.write_text("\n".join((shared / "phrases" / "mackenzie-soukoreff-500.txt").read_text().splitlines()[:100]))
    small = _layout_copy(tmp_path, "small", size_scale=0.6, pitch_scale=0.6)
    out = tmp_path / "out"
    proc = run_cli("compare", LAYOUT, small, phrases, "--lowercase", "--condition", "surface", "-o", out, timeout=3600)
    assert proc.returncode == 0, proc.stderr
    s = pd.read_csv(out / "summary.csv").set_index("metric")
    assert s.loc["cer_pt", "n_phrases"] == 100
    assert s.loc["cer_pt", "finding"] == "worse" and s.loc["cer_pt", "ci_low"] > 0
    verdict = next(line for line in proc.stdout.splitlines() if line.startswith("small vs dudley2019-hex, surface:"))
    assert "CER +" in verdict and ("small is worse" in verdict or "mixed" in verdict)
