"""Tuning: beats the default parameters on synthetic traces, resumes, reports the random baseline."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from vkbd.decode.decoder import DOMAINS, DecoderParams
from vkbd.decode.session import Session, SessionSpec
from conftest import hex_qwerty_keymap
from vkbd.decode.synthetic import SyntheticConfig, synthesize
from vkbd.errors import VkbdError
from vkbd.tune.tuner import PARAM_NAMES, SerialExecutor, TuneConfig, random_params, tune, win_rate

PHRASES = ["my watch fell in the water", "the quick brown fox jumps over the lazy dog",
           "we are subjects and must obey", "this is a very good idea", "prevailing wind from the east",
           "never too rich and never too thin", "breathing is difficult", "i can see the rings on saturn",
           "elephants are afraid of mice", "the sun rises in the east", "a good stimulus promotes growth",
           "what a lovely morning"]


@pytest.fixture(scope="module")
def traces(tmp_path_factory, decoder_cache):
    d = tmp_path_factory.mktemp("tune")
    mp = pytest.MonkeyPatch()
    mp.setenv("VKBD_CACHE_DIR", str(decoder_cache))
    km = hex_qwerty_keymap()
    # noisier than the default touch model assumes, so the defaults are visibly wrong
    for name, seed in (("tune", 1), ("eval", 2)):
        synthesize(PHRASES, km, SyntheticConfig(sigma_mm=6.5, space_sigma_y_mm=3.0, p_insert=0.03, p_omit=0.03,
                                                seed=seed)).to_csv(d / f"{name}.csv", index=False)
    yield d
    mp.undo()


def _serial(_workers):
    return SerialExecutor()


def test_tuning_beats_defaults_and_resumes(traces):
    spec = SessionSpec(traces=str(traces / "tune.csv"))
    out = traces / "run"
    res = tune(spec, TuneConfig(iterations=8, parallel=4, seed=3), out, executor_factory=_serial)
    hist = pd.read_csv(out / "history.csv")
    assert len(hist) == 8 and hist["round"].tolist() == [0] * 4 + [1] * 4
    with pytest.raises(VkbdError, match="--resume"):
        tune(spec, TuneConfig(iterations=16, parallel=4), out, executor_factory=_serial)
    res = tune(spec, TuneConfig(iterations=24, parallel=8, seed=3, resume=True), out,
               eval_spec=SessionSpec(traces=str(traces / "eval.csv")), executor_factory=_serial)
    hist2 = pd.read_csv(out / "history.csv")
    assert len(hist2) == 24
    pd.testing.assert_frame_equal(hist2.iloc[:8], hist)  # resumed, not restarted
    again = hist2.iloc[8:][PARAM_NAMES].round(9).merge(hist[PARAM_NAMES].round(9))
    assert again.empty, again  # no point evaluated twice (a resumed optimizer once re-drew the first ones)
    assert hist2["round"].max() == 3
    for name, (lo, hi) in DOMAINS.items():
        assert hist2[name].between(lo, hi).all()
    assert (hist2[["ins_penalty", "del_penalty"]] == hist2[["ins_penalty", "del_penalty"]].round()).all().all()

    default = Session(spec).mean_cer_corr()  # the built-in set of the traces' condition
    assert res.best_cer_corr < default
    best = json.loads((out / "best.json").read_text())
    assert set(best["params"]) == set(DOMAINS) and isinstance(best["params"]["ins_penalty"], int)
    assert best["cer_corr"] == pytest.approx(hist2["cer_corr"].min())
    eval_session = Session(SessionSpec(traces=str(traces / "eval.csv")))
    assert best["eval"]["tuned_cer_corr"] == pytest.approx(eval_session.mean_cer_corr(res.best))
    assert best["eval"]["default_cer_corr"] == pytest.approx(eval_session.mean_cer_corr())
    assert (out / "convergence.png").read_bytes()[:4] == b"\x89PNG"


def test_random_baseline_and_win_rate(traces):
    spec = SessionSpec(traces=str(traces / "tune.csv"))
    out = traces / "rb"
    tune(spec, TuneConfig(iterations=8, parallel=8, seed=0, baseline_random=8), out, executor_factory=_serial)
    rb = pd.read_csv(out / "random-baseline.csv")
    assert len(rb) == 8
    summary = json.loads((out / "best.json").read_text())["random_baseline"]
    rate, top = win_rate(json.loads((out / "best.json").read_text())["eval"]["tuned_cer_corr"], rb["cer_corr"])
    assert summary["win_rate_vs_best_quarter"] == rate and len(top) == 2


def test_win_rate_counts_ties_half():
    rate, top = win_rate(0.1, np.array([0.3, 0.1, 0.05, 0.2, 0.5, 0.6, 0.7, 0.8]))
    assert top.tolist() == [0.05, 0.1] and rate == 0.25


def test_random_params_in_domains():
    ps = random_params(50, seed=1)
    assert len(ps) == 50
    for p in ps:
        DecoderParams.from_list(p)
        assert isinstance(p[0], int) and isinstance(p[2], float)
    assert random_params(5, 2) == random_params(5, 2)
    for p in ps:
        for v, (lo, hi) in zip(p, DOMAINS.values()):
            assert lo <= v <= hi


def test_wide_domain_reaches_beyond_the_papers():
    from vkbd.decode.decoder import WIDE_DOMAINS

    ps = random_params(200, seed=3, domain="wide")
    names = list(WIDE_DOMAINS)
    for p in ps:
        DecoderParams.from_list(p)
    var_x = [p[names.index("var_x_mm2")] for p in ps]
    assert max(var_x) > DOMAINS["var_x_mm2"][1]
    with pytest.raises(VkbdError, match="--domain"):
        random_params(1, 0, domain="huge")


def test_bad_history_is_rejected(traces, tmp_path):
    (tmp_path / "history.csv").write_text("evaluation,round,ins_penalty\n0,0,-3\n")
    with pytest.raises(VkbdError, match="missing column"):
        tune(SessionSpec(traces=str(traces / "tune.csv")), TuneConfig(iterations=8, resume=True), tmp_path,
             executor_factory=_serial)


def test_process_pool_evaluation(traces):
    """The default executor (worker processes) gives the same numbers as in-process evaluation."""
    from vkbd.decode.session import evaluate_params
    from vkbd.tune.tuner import default_executor

    spec = SessionSpec(traces=str(traces / "tune.csv"))
    xs = [DecoderParams().as_list(), [-5, -9, 20.0, 10.0, 0.8]]
    ex = default_executor(2)
    try:
        ys = list(ex.map(evaluate_params, xs, [spec] * 2))
    finally:
        ex.shutdown()
    assert ys == [evaluate_params(x, spec) for x in xs]


def _blas_threads(_=None) -> list[int]:
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_optimizer_and_workers_use_one_blas_thread():
    """Multi-threaded BLAS on the tiny GP matrices made ask() ~3.5x slower on a loaded 2-core machine."""
    from vkbd.tune.tuner import default_executor, single_blas_thread

    with single_blas_thread():
        assert set(_blas_threads()) <= {1}
    ex = default_executor(2)
    try:
        per_worker = list(ex.map(_blas_threads, [0, 1]))
    finally:
        ex.shutdown()
    assert all(set(t) <= {1} for t in per_worker)


def test_tune_cli_on_a_dask_scheduler(traces, tmp_path):
    """`vkbd tune decoder --scheduler ADDRESS` evaluates its points on an existing dask cluster."""
    import os
    import subprocess
    import sys

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        out = tmp_path / "t"
        proc = subprocess.run([sys.executable, "-m", "vkbd", "tune", "decoder", str(traces / "tune.csv"),
                               "--iterations", "4", "--parallel", "4", "--scheduler", cluster.scheduler_address,
                               "-o", str(out)], capture_output=True, text=True, env=dict(os.environ), timeout=300)
        assert proc.returncode == 0, proc.stderr
        history = pd.read_csv(out / "history.csv")
        assert len(history) == 4 and history["cer_corr"].between(0, 1).all()
        # the cluster really did the work
        assert any("evaluate_params" in str(k) for k in client.run_on_scheduler(
            lambda dask_scheduler: list(dask_scheduler.task_prefixes)))
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conftest import invoke

    proc = invoke("tune", "decoder", traces / "tune.csv", "--iterations", "4", "--scheduler", "tcp://127.0.0.1:1",
                  "-o", tmp_path / "u")
    assert proc.returncode == 2 and "--scheduler tcp://127.0.0.1:1" in proc.stderr and "Traceback" not in proc.stderr


def test_tuning_output_records_what_it_was_computed_from(traces, tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conftest import invoke

    from vkbd.files import sha256_of

    out = tmp_path / "run"
    r = invoke("tune", "decoder", traces / "tune.csv", "--eval", traces / "eval.csv", "--iterations", "2",
               "--parallel", "2", "--workers", "1", "-o", out)
    assert r.returncode == 0, r.stderr
    made = json.loads((out / "best.json").read_text())["made_from"]
    assert made["traces"]["traces_sha256"] == sha256_of(traces / "tune.csv")
    assert made["eval"]["traces_sha256"] == sha256_of(traces / "eval.csv")
    assert made["traces"]["layout"] == "dudley2019-hex-fingertip" and len(made["traces"]["layout_sha256"]) == 64
    # an output directory that is an input file, and a --layout other than the recorded one, are refused
    r = invoke("tune", "decoder", traces / "tune.csv", "-o", traces / "tune.csv")
    assert r.returncode == 2 and "-o" in r.stderr and "Traceback" not in r.stderr
    from vkbd import provenance

    root = Path(__file__).resolve().parents[1]
    compact = root / "layouts/compact-hex20.json"
    stamped = provenance.stamp(pd.read_csv(traces / "tune.csv"), dict(layout="compact-hex20",
                                                                       layout_sha256=sha256_of(compact)))
    stamped.to_csv(tmp_path / "s.csv", index=False)
    r = invoke("tune", "decoder", tmp_path / "s.csv", "--layout", root / "layouts/dudley2019-hex.json",
               "-o", tmp_path / "x")
    assert r.returncode == 2 and "is not the layout" in r.stderr and "compact-hex20" in r.stderr
    assert not (tmp_path / "x").exists()
