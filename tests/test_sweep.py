"""`vkbd sweep`: grid parsing, variants, and real dask execution (LocalClusters of worker processes).

Simulation uses an untrained policy of the shipped kind (conftest's `random_policy`): these tests are about planning,
execution, retries and resume, not typing quality; it rarely hits keys, so phrases are 2-3 characters.
Each test that needs a cluster gets its own, and faults are injected, not timed: a worker plugin kills
the worker that starts the first task, a result store raises KeyboardInterrupt after its second record.
"""

import json
import logging
import os

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT, assert_user_error, export_untrained_policy, run_cli, run_cli_in_process
from vkbd.errors import VkbdError
from vkbd.sweep.grid import grid_points, parse_param, parse_params

LAYOUT = ROOT / "layouts" / "dudley2019-hex.json"


@pytest.fixture
def cluster(request):
    """A LocalCluster of its own for one test (`@pytest.mark.workers(n)`, default 1 worker process)."""
    from distributed import Client, LocalCluster

    marker = request.node.get_closest_marker("workers")
    lc = LocalCluster(n_workers=marker.args[0] if marker else 1, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.WARNING)
    client = Client(lc)
    try:
        yield lc, client
    finally:
        client.close()
        lc.close()


@pytest.fixture
def vkbd(capsys, monkeypatch):
    """`vkbd ARGS` in this process, through the real entry point."""
    return lambda *args: run_cli_in_process(capsys, monkeypatch, *args)


def _phrases(tmp_path, *lines):
    p = tmp_path / "phrases.txt"
    p.write_text("\n".join(lines) + "\n")
    return p


def _records(out):
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _kill_worker_at_first_task(marker):
    """A worker plugin: the worker that starts the first sweep task on the cluster writes "PID KEY" to
    `marker` and dies (os._exit, like a kill -9). Creating the marker exclusively makes it happen once."""
    from distributed import WorkerPlugin

    class KillAtFirstTask(WorkerPlugin):
        def transition(self, key, start, finish, **kwargs):
            if finish != "executing" or not str(key).startswith("vkbd-sweep-"):
                return
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.write(fd, f"{os.getpid()} {key}".encode())
            os.close(fd)
            os._exit(1)

    return KillAtFirstTask()


# ---- grid ------------------------------------------------------------------------------------------------
def test_grid_parsing():
    assert parse_param("key_scale=0.6:1.4:0.1").values == (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4)
    assert parse_param("tilt_deg=0:40:10").values == (0.0, 10.0, 20.0, 30.0, 40.0)
    assert parse_param("distance_m=0.3:0.5:0.15").values == (0.3, 0.45)  # stop off the grid: not included
    assert parse_param("tilt_deg=-10, 5,30").values == (-10.0, 5.0, 30.0)
    assert parse_param("distance_m=0.4").values == (0.4,)
    pts = grid_points(parse_params(["key_scale=0.8:1.0:0.2", "tilt_deg=0,20,40"]))
    assert [p.index for p in pts] == list(range(6))
    assert pts[0].as_dict == {"key_scale": 0.8, "tilt_deg": 0.0}
    assert pts[4].as_dict == {"key_scale": 1.0, "tilt_deg": 20.0}  # first parameter varies slowest
    assert pts[4].label == "key_scale=1, tilt_deg=20"


@pytest.mark.parametrize("specs, fragment", [
    (["key_scale"], "expected NAME=START:STOP:STEP"),
    (["size=1"], "unknown parameter 'size'"),
    (["key_scale="], "no values"),
    (["key_scale=0.6:1.4"], "three numbers"),
    (["key_scale=0.6:1.4:0"], "step must be positive"),
    (["key_scale=1.4:0.6:0.1"], "stop 0.6 is below start 1.4"),
    (["key_scale=0.6:x:0.1"], "stop 'x' is not a number"),
    (["key_scale=0:1:0.5"], "key_scale = 0 is outside (0, 10]"),
    (["tilt_deg=0:120:30"], "tilt_deg = 120 is outside [-90, 90]"),
    (["distance_m=0.4,,0.5"], "empty value"),
    (["distance_m=0.4,0.4"], "0.4 given twice"),
    (["distance_m=nan"], "not a finite number"),
    (["key_scale=0.01:1.5:0.001"], "more than the 200 allowed"),
    (["key_scale=1", "key_scale=2"], "already swept by --param key_scale=1"),
    ([], "give at least one"),
])
def test_bad_grid_specs(specs, fragment):
    with pytest.raises(VkbdError) as exc:
        parse_params(specs)
    assert fragment in str(exc.value)
    assert "--param" in str(exc.value)


def test_cli_errors_before_any_cluster(tmp_path, random_policy, vkbd):
    phrases = _phrases(tmp_path, "ab")
    assert_user_error(vkbd("sweep", LAYOUT, phrases, "--param", "key_scale=1:0.5:0.1"), "--param key_scale=1:0.5:0.1",
                      "below start")
    assert_user_error(vkbd("sweep", LAYOUT, phrases, "--param", "key_scale=1", "--policy", random_policy,
                           "--condition", "surface", "-o", tmp_path / "o"), "trained for condition 'mid-air'")
    assert_user_error(vkbd("sweep", LAYOUT, phrases, "--param", "key_scale=1", "--hands", "3"), "--hands")
    assert not (tmp_path / "o").exists()


# ---- recommendation: only where the paired intervals support it ---------------------------------------------
def _recommend(cer_by_key: dict[float, np.ndarray], param: str = "key_scale") -> str:
    """The recommendation for a one-parameter sweep whose per-phrase CERs (fractions) are given."""
    from types import SimpleNamespace

    from vkbd.sweep.grid import GridPoint
    from vkbd.sweep.report import build_tables, recommend

    points = [GridPoint(i, ((param, k),)) for i, k in enumerate(cer_by_key)]
    plan = SimpleNamespace(param_names=[param], points=points, decoder_params=None, tasks=[],
                           variants=[SimpleNamespace(point=p, reachable=True) for p in points])
    records = {f"t{p.index}": {"status": "ok", "point": p.index, "task": f"t{p.index}", "rows": [
        dict(phrase_id=j, repeat=0, stimulus="abc", typed="abc", n_touches=3, wpm=20.0 + p.index, cer=c,
             iki_ms=300.0) for j, c in enumerate(cers)]} for p, cers in zip(points, cer_by_key.values())}
    plan.tasks = [SimpleNamespace(point=r["point"], task_id=t) for t, r in records.items()]
    phrases, summary = build_tables(plan, records)
    return recommend(plan, phrases, summary)


def test_recommendation_needs_evidence():
    rng = np.random.default_rng(0)
    hard = rng.uniform(0.0, 0.3, 40)  # how hard each phrase is, on every keyboard (common random numbers)
    # a large key is clearly better than a small one: the paired difference excludes 0
    rec = _recommend({0.8: hard + 0.10, 1.2: hard})
    assert rec.startswith("recommendation: key_scale=1.2: the lowest CER"), rec
    # a smaller key that is within 1 point of the best with 95 % confidence is the advice
    rec = _recommend({0.8: hard + 0.002, 1.2: hard})
    assert rec.startswith("recommendation: key_scale=0.8: the smallest key size whose CER is within 1 point"), rec
    assert "+0.2 points [" in rec
    # noise that the intervals cannot resolve: no advice, and the points named
    noisy = hard + rng.normal(0, 0.08, 40)
    rec = _recommend({0.8: noisy, 1.0: hard})
    assert rec.startswith("no significant difference in CER between key_scale="), rec
    assert "key_scale=0.8" in rec and "key_scale=1" in rec and "over 40 phrases" in rec
    # five phrases: never advice
    rec = _recommend({0.8: hard[:5] + 0.1, 1.2: hard[:5]})
    assert rec.startswith("no recommendation: 5 phrase(s) per grid point are too few"), rec
    # other parameters: the fastest variant that is as good, or no advice
    rec = _recommend({0.5: hard, 0.4: hard + 0.001}, param="distance_m")  # 0.4 is the faster one here
    assert rec.startswith("recommendation: distance_m=0.4: the fastest variant"), rec
    assert _recommend({0.5: hard, 0.4: noisy}, param="distance_m").startswith("no significant difference")


def test_summary_intervals_stay_inside_the_phrases_range():
    rng = np.random.default_rng(1)
    for n in (2, 5, 500):
        cers = {1.0: np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.5, 1.0, n))}
        from types import SimpleNamespace

        from vkbd.sweep.grid import GridPoint
        from vkbd.sweep.report import build_tables

        p = GridPoint(0, (("key_scale", 1.0),))
        plan = SimpleNamespace(param_names=["key_scale"], points=[p], decoder_params=None,
                               tasks=[SimpleNamespace(point=0, task_id="t")],
                               variants=[SimpleNamespace(point=p, reachable=True)])
        rows = [dict(phrase_id=j, repeat=0, stimulus="abc", typed="ab", n_touches=2, wpm=w, cer=c, iki_ms=i)
                for j, (c, w, i) in enumerate(zip(cers[1.0], rng.lognormal(3, 1, n), rng.lognormal(6, 1, n)))]
        _, summary = build_tables(plan, {"t": {"status": "ok", "point": 0, "task": "t", "rows": rows}})
        for m, col, f in (("cer_pct", "cer", 100), ("wpm", "wpm", 1), ("iki_ms", "iki_ms", 1)):
            r = summary[summary.metric == m].iloc[0]
            v = np.array([row[col] for row in rows]) * f
            assert v.min() <= r.ci95_low <= r["mean"] <= r.ci95_high <= v.max(), (n, m)


# ---- execution -------------------------------------------------------------------------------------------
def test_three_point_sweep(tmp_path, random_policy):
    """The default path, as a user runs it (a subprocess: the smoke test of the verb): the command starts
    its own LocalCluster (2 workers) and closes it."""
    from vkbd.layout import load_layout
    from vkbd.simulate.engine import SimConfig, simulate

    texts = ["ab", "hi", "ce"]
    out = tmp_path / "out"
    proc = run_cli("sweep", LAYOUT, _phrases(tmp_path, *texts), "--param", "key_scale=0.8:1.2:0.2", "--policy",
                   random_policy, "--workers", "2", "--shard-size", "2", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "on 2 worker(s)" in proc.stderr
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.columns) == ["point", "key_scale", "status", "metric", "mean", "ci95_low", "ci95_high", "n", "note"]
    assert len(summary) == 3 * 3 and set(summary.metric) == {"wpm", "cer_pct", "iki_ms"}
    assert sorted(set(summary.key_scale)) == [0.8, 1.0, 1.2] and set(summary.status) == {"ok"}
    cer = summary[summary.metric == "cer_pct"]
    assert (cer.n == 3).all() and ((cer.ci95_low <= cer["mean"]) & (cer["mean"] <= cer.ci95_high)).all()
    phrases = pd.read_csv(out / "phrases.csv", keep_default_na=False, na_values=[""])
    assert len(phrases) == 9 and sorted(phrases.phrase_id.unique()) == [0, 1, 2]
    # the cluster's result for a shard is exactly a direct simulation of that variant with the shard's seed
    variant = load_layout(LAYOUT).scaled(key_scale=1.2)
    _, direct = simulate(variant, texts[2:], random_policy, SimConfig(condition="mid-air", seed=1, workers=1))
    got = phrases[(phrases.key_scale == 1.2) & (phrases.phrase_id == 2)].iloc[0]
    assert (got.typed if isinstance(got.typed, str) else "") == direct.typed[0] and np.isclose(got.cer, direct.cer[0])
    assert np.allclose(cer["mean"], [100 * phrases[phrases.key_scale == k].cer.mean() for k in (0.8, 1.0, 1.2)])
    assert {f.name for f in (out / "plots").iterdir()} == {"wpm_vs_key_scale.png", "cer_pct_vs_key_scale.png",
                                                          "iki_ms_vs_key_scale.png"}
    rec = (out / "recommendation.txt").read_text()
    assert rec.startswith("no recommendation: 3 phrase(s) per grid point are too few") and "lowest mean CER" in rec
    assert rec.strip() in proc.stdout
    assert all(r["status"] == "ok" and r["attempts"] == 1 for r in _records(out))


def test_unreachable_variant_reported(tmp_path, random_policy, cluster, vkbd):
    out = tmp_path / "out"
    proc = vkbd("sweep", LAYOUT, _phrases(tmp_path, "ab", "hi"), "--param", "distance_m=0.4,0.7", "--policy",
                random_policy, "--scheduler", cluster[0].scheduler_address, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "unreachable: distance_m=0.7: key" in proc.stderr
    s = pd.read_csv(out / "summary.csv")
    far = s[s.distance_m == 0.7]
    assert len(far) == 3 and set(far.status) == {"unreachable"} and far["mean"].isna().all() and (far.n == 0).all()
    assert far.note.str.contains("beyond the arm's reach").all()
    assert set(s[s.distance_m == 0.4].status) == {"ok"}
    assert {r["point"] for r in _records(out)} == {0}  # nothing simulated for the unreachable point
    assert "1 grid point(s) out of reach" in proc.stdout


def test_condition_defaults_to_the_policys_own(tmp_path, cluster, vkbd):
    surface = export_untrained_policy(tmp_path / "random-surface", "surface")
    out = tmp_path / "out"
    proc = vkbd("sweep", LAYOUT, _phrases(tmp_path, "ab"), "--param", "key_scale=1", "--policy", surface,
                "--scheduler", cluster[0].scheduler_address, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "sweep.json").read_text())["condition"] == "surface"


def test_task_errors_are_retried_once_then_reported(tmp_path, cluster):
    """The retry loop on a real cluster: a transient failure is retried, a persistent one reported."""
    from vkbd.sweep.runner import execute

    marker = tmp_path / "failed-once"

    def flaky(x):
        if x == 1 and not os.path.exists(marker):
            open(marker, "w").close()
            raise RuntimeError("transient")
        return x * 2

    def broken(x):
        raise ValueError(f"bad input {x}")

    done, retried = {}, []
    execute(cluster[1], [("a", 1), ("b", 2)], flaky, lambda t, a, r, e: done.__setitem__(t, (a, r, e)),
            on_retry=lambda t, a, e: retried.append((t, a)))
    assert retried == [("a", 1)]
    assert done == {"a": (2, 2, None), "b": (1, 4, None)}  # "a" succeeded on its second attempt
    done.clear()
    execute(cluster[1], [("c", 3)], broken, lambda t, a, r, e: done.__setitem__(t, (a, r, e)))
    attempts, result, error = done["c"]
    assert attempts == 2 and result is None and "bad input 3" in str(error)


@pytest.mark.workers(2)
def test_worker_killed_mid_task(tmp_path, random_policy, cluster, vkbd):
    """The worker running a sweep task dies: the task runs again elsewhere and the sweep completes."""
    lc, client = cluster
    marker = tmp_path / "killed"
    client.register_plugin(_kill_worker_at_first_task(str(marker)))
    out = tmp_path / "out"
    phrases = _phrases(tmp_path, "abc", "hid", "cef", "dog")
    proc = vkbd("sweep", LAYOUT, phrases, "--param", "key_scale=0.9,1.1", "--policy", random_policy,
                "--shard-size", "2", "--scheduler", lc.scheduler_address, "-o", out)
    assert proc.returncode == 0, proc.stderr
    pid, key = marker.read_text().split()
    task = "-".join(key.split("-")[3:5])  # vkbd-sweep-RUN-pPPPP-sSSS-tryN
    recs = {r["task"]: r for r in _records(out)}
    assert len(recs) == 4 and all(r["status"] == "ok" and r["attempts"] == 1 for r in recs.values())
    assert recs[task]["pid"] != int(pid)  # computed again, by the other (or the restarted) worker
    assert set(pd.read_csv(out / "summary.csv").status) == {"ok"}


def test_interrupted_run_keeps_results_and_resumes(tmp_path, random_policy, cluster, vkbd, monkeypatch):
    from vkbd.sweep.store import ResultStore

    out = tmp_path / "out"
    phrases = _phrases(tmp_path, "ab", "hi", "ce", "do")
    args = ["sweep", LAYOUT, phrases, "--param", "key_scale=0.6:1.6:0.2", "--policy", random_policy,
            "--shard-size", "2", "--scheduler", cluster[0].scheduler_address, "-o", out]
    total = 6 * 2
    append = ResultStore.append

    def append_then_interrupt(self, rec):
        append(self, rec)
        if len(self.path.read_text().splitlines()) == 2:
            raise KeyboardInterrupt  # Ctrl-C, landing once two results are on disk

    with monkeypatch.context() as m:
        m.setattr(ResultStore, "append", append_then_interrupt)
        proc = vkbd(*args)
    assert proc.returncode == 130, proc.stderr
    results = out / "results.jsonl"
    kept = results.read_text().splitlines()
    assert len(kept) == 2
    assert not (out / "summary.csv").exists()
    with open(results, "a") as fh:
        fh.write('{"task": "p0005-s0')  # a line cut short by a kill
    assert_user_error(vkbd(*args), "already holds a sweep", "--resume")
    assert_user_error(vkbd(*args, "--resume", "--repeats", "2"), "--resume", "repeats differs")
    proc = vkbd(*args, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "2 already finished (--resume)" in proc.stderr
    lines = results.read_text().splitlines()
    assert lines[:2] == kept and len(lines) == total  # finished results kept as they were, none twice
    assert {json.loads(x)["task"] for x in lines} == {f"p{p:04d}-s{s:03d}" for p in range(6) for s in range(2)}
    s = pd.read_csv(out / "summary.csv")
    assert set(s.status) == {"ok"} and (s[s.metric == "cer_pct"].n == 4).all()


def test_decoder_params_add_cer_corr(tmp_path, random_policy, cluster, vkbd):
    from vkbd.metrics import cer
    from vkbd.sweep.runner import SweepConfig, plan_sweep

    bad = tmp_path / "bad.json"
    bad.write_text('{"lam": 5}')
    phrases = _phrases(tmp_path, "of", "an")
    with pytest.raises(VkbdError, match="lam"):
        plan_sweep(SweepConfig(layout=LAYOUT, phrases=phrases, params=tuple(parse_params(["key_scale=1"])),
                               out_dir=tmp_path / "x", policy=random_policy, decoder_params=bad))
    params = tmp_path / "p.json"
    params.write_text('{"params": {"lam": 0.6}}')  # the form `vkbd tune decoder` writes
    out = tmp_path / "out"
    proc = vkbd("sweep", LAYOUT, phrases, "--param", "key_scale=1", "--policy", random_policy, "--decoder-params",
                params, "--scheduler", cluster[0].scheduler_address, "-o", out)
    assert proc.returncode == 0, proc.stderr
    df = pd.read_csv(out / "phrases.csv", keep_default_na=False, na_values=[""])
    assert len(df) == 2 and {"decoded", "cer_corr"} <= set(df.columns)
    for r in df.itertuples():
        assert np.isclose(r.cer_corr, cer(r.stimulus, r.decoded if isinstance(r.decoded, str) else ""))
    s = pd.read_csv(out / "summary.csv")
    assert np.isclose(s[s.metric == "cer_corr_pct"]["mean"].iloc[0], 100 * df.cer_corr.mean())
    assert (out / "recommendation.txt").read_text().startswith("no recommendation: ")  # 2 phrases, one point


def test_a_worker_never_reuses_a_policy_copy_with_other_metadata(tmp_path, monkeypatch):
    """Same weights, other behaviour (a re-export under a newer task record): each gets its own copy."""
    import hashlib

    from vkbd.sweep import worker

    monkeypatch.setattr(worker.tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.setattr(worker, "_POLICY_DIRS", {})
    weights = b"the same weights"
    sha = hashlib.sha256(weights).hexdigest()
    old = worker.PolicyBlob(sha256=sha, metadata=b'{"task": {}}', weights=weights)
    new = worker.PolicyBlob(sha256=sha, metadata=b'{"task": {"start_motor": "hold"}}', weights=weights)
    a = worker.materialize_policy(old)
    monkeypatch.setattr(worker, "_POLICY_DIRS", {})  # a new worker process finds the earlier copy on disk
    b = worker.materialize_policy(new)
    assert a != b
    assert (a / worker.METADATA).read_bytes() == old.metadata and (b / worker.METADATA).read_bytes() == new.metadata
