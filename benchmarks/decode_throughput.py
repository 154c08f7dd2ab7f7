"""Decoder throughput and tuning-run time, against the plain-Python search as the baseline.

    nice -n 10 python benchmarks/decode_throughput.py [--phrases 160] [--evaluations 96] [--baseline-evaluations 16]

Traces: touches drawn from per-key Gaussians over the default layout for phrases sampled from
../shared/phrases/mackenzie-soukoreff-500.txt. The baseline (`search_word_reference`) is the same
token-passing search written as Python loops over dicts; its tuning run is timed for
--baseline-evaluations evaluations (the full 96 would take many minutes) and its per-evaluation cost
is reported next to ours. With --corpus-lm DIR, also compares CER_corr with those models.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from vkbd.decode.decoder import DecoderParams
from vkbd.decode.keymap import load_keymap
from vkbd.decode.session import Session, SessionSpec
from vkbd.decode.synthetic import SyntheticConfig, read_phrase_set, synthesize
from vkbd.tune.tuner import TuneConfig, tune

REPO = Path(__file__).resolve().parents[1]
PHRASES = REPO.parent / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"


def words_per_second(session: Session, params: DecoderParams, repeats: int = 1) -> float:
    t = time.perf_counter()
    for _ in range(repeats):
        session.mean_cer_corr(params)
    return repeats * session.n_words / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--phrases", type=int, default=160)
    ap.add_argument("--evaluations", type=int, default=96)
    ap.add_argument("--baseline-evaluations", type=int, default=16)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--corpus-lm", type=Path, default=None)
    args = ap.parse_args()
    if not PHRASES.is_file():
        sys.exit(f"{PHRASES} not found: this benchmark needs the shared phrase set")

    km = load_keymap()
    tmp = Path(tempfile.mkdtemp(prefix="vkbd-bench-"))
    phrases, ids = read_phrase_set(PHRASES, args.phrases, seed=0)
    noise = dict(sigma_mm=6.0, space_sigma_y_mm=3.0, p_insert=0.02, p_omit=0.02)
    synthesize(phrases, km, SyntheticConfig(seed=1, **noise), ids).to_csv(tmp / "tune.csv", index=False)
    eval_phrases, eval_ids = read_phrase_set(PHRASES, args.phrases, seed=1)
    synthesize(eval_phrases, km, SyntheticConfig(seed=2, participant="gauss-eval", **noise),
               eval_ids).to_csv(tmp / "eval.csv", index=False)

    print(f"# decode_throughput: {args.phrases} phrases, touches ~ N(key, {noise['sigma_mm']} mm) "
          f"+ {noise['p_insert']:.0%} insertions, {noise['p_omit']:.0%} omissions; CPUs {os.cpu_count()}")
    t = time.perf_counter()
    fast = Session(SessionSpec(traces=str(tmp / "tune.csv")))
    print(f"load (models + lexicon + traces): {time.perf_counter() - t:.2f} s; lexicon nodes {fast.decoder.lex.n_nodes}, "
          f"words in traces {fast.n_words}")
    ref = Session(SessionSpec(traces=str(tmp / "tune.csv"), reference=True))
    p = DecoderParams()
    wps_fast = words_per_second(fast, p, 2)
    wps_ref = words_per_second(ref, p, 1)
    print(f"words/s on one core: numpy trie search {wps_fast:.0f}, plain-Python search (baseline) {wps_ref:.0f}, "
          f"ratio {wps_fast / wps_ref:.1f}x")

    # where the time goes inside one evaluation
    import cProfile
    import pstats

    pr = cProfile.Profile()
    pr.enable()
    fast.mean_cer_corr(p)
    pr.disable()
    st = pstats.Stats(pr)
    tot = st.total_tt  # type: ignore[attr-defined]
    parts = {}
    for (fname, _, func), (_, _, tt, ct, _) in st.stats.items():  # type: ignore[attr-defined]
        if func in ("search_word", "touch_loglik", "_lexicon_lp", "segment_candidates", "levenshtein",
                    "_char_lp"):
            parts[func] = ct
    print("one evaluation, cumulative s: " + ", ".join(f"{k} {v:.3f}" for k, v in sorted(parts.items())) +
          f" (total {tot:.3f})")

    def run(spec: SessionSpec, n: int, name: str):
        t = time.perf_counter()
        res = tune(spec, TuneConfig(iterations=n, parallel=8, workers=args.workers, seed=0), tmp / name)
        wall = time.perf_counter() - t
        tm = res.timings["timings_this_invocation"]
        return wall, tm, res

    wall, tm, res = run(SessionSpec(traces=str(tmp / "tune.csv")), args.evaluations, "tune-fast")
    print(f"tuning run, {args.evaluations} evaluations x {args.phrases} phrases, {args.workers} workers: "
          f"{wall:.1f} s wall (skopt ask {tm['ask_s']:.1f} s, tell {tm['tell_s']:.1f} s, evaluations "
          f"{tm['evaluate_s']:.1f} s incl. worker start-up)")
    per_round = res.history.groupby("round")["ask_s"].first()
    print("ask s per round: " + ", ".join(f"{v:.1f}" for v in per_round))
    wall_b, tm_b, _ = run(SessionSpec(traces=str(tmp / "tune.csv"), reference=True), args.baseline_evaluations,
                          "tune-ref")
    per_fast = tm["evaluate_s"] / args.evaluations
    per_ref = tm_b["evaluate_s"] / args.baseline_evaluations
    est = tm["ask_s"] + per_ref * args.evaluations
    print(f"baseline tuning, {args.baseline_evaluations} evaluations: {wall_b:.1f} s wall (ask {tm_b['ask_s']:.1f} s, "
          f"evaluations {tm_b['evaluate_s']:.1f} s); evaluation wall per point: ours {per_fast:.2f} s, baseline "
          f"{per_ref:.2f} s ({per_ref / per_fast:.1f}x); baseline {args.evaluations}-evaluation run estimated "
          f"{est:.0f} s vs ours {wall:.0f} s ({est / wall:.1f}x)")

    ev = Session(SessionSpec(traces=str(tmp / "eval.csv")))
    raw = float(ev.decode(p)["cer"].mean())
    print(f"CER on eval traces (nearest key, no decoder) {100 * raw:.2f} %; CER_corr default params "
          f"{100 * ev.mean_cer_corr(p):.2f} %, tuned {100 * ev.mean_cer_corr(res.best):.2f} % "
          f"(tuned: {res.best.model_dump()})")
    if args.corpus_lm is not None:
        evc = Session(SessionSpec(traces=str(tmp / "eval.csv"), lm_dir=str(args.corpus_lm)))
        wall_c, _, res_c = run(SessionSpec(traces=str(tmp / "tune.csv"), lm_dir=str(args.corpus_lm)),
                               args.evaluations, "tune-corpus")
        print(f"with LMs from {args.corpus_lm}: CER_corr default params {100 * evc.mean_cer_corr(p):.2f} %, tuned "
              f"{100 * evc.mean_cer_corr(res_c.best):.2f} % (its own {args.evaluations}-evaluation tuning, {wall_c:.0f} s)")


if __name__ == "__main__":
    main()
