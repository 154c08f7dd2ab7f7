"""`vkbd tune decoder`."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

tune_app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)


@tune_app.callback()
def _group() -> None:
    """Tune decoder parameters."""  # a callback keeps this a command group even with a single command


class _Borrowed:
    """A cluster executor lent to `tune` for the run: `tune` shuts its executor down, the cluster stays ours."""

    def __init__(self, ex):
        self.ex = ex

    def map(self, fn, *iterables):
        return self.ex.map(fn, *iterables)

    def shutdown(self, wait: bool = True) -> None:
        pass


@tune_app.command("decoder")
def tune_decoder_command(
    traces: Path = typer.Argument(..., help="traces to tune on (e.g. the model's, docs/traces.md)"),
    eval_traces: Optional[Path] = typer.Option(None, "--eval", help="traces to score the chosen parameters on"),
    iterations: int = typer.Option(96, "--iterations", help="total evaluations (rounds of --parallel points)"),
    parallel: int = typer.Option(8, "--parallel", help="points per round, ask(n_points=..., strategy='cl_min')"),
    workers: Optional[int] = typer.Option(None, "--workers", help="worker processes (default: min(parallel, CPUs))"),
    baseline_random: int = typer.Option(0, "--baseline-random", help="also score N random parameter sets"),
    seed: int = typer.Option(0, "--seed", help="optimizer / random-baseline seed"),
    domain: str = typer.Option("paper", "--domain", help="search space: paper (Sect. 3.7's domains) or wide "
                               "(for touches noisier than the paper's; docs/decoder.md)"),
    output: Path = typer.Option(Path("tune-decoder"), "-o", "--output", help="output directory"),
    resume: bool = typer.Option(False, "--resume", help="continue from OUTPUT/history.csv"),
    layout: Optional[Path] = typer.Option(None, "--layout", help="layout JSON (default: the one the traces record, "
                                          "else the shipped default); must be the recorded file when they record one"),
    lm: Optional[Path] = typer.Option(None, "--lm", help="language-model dir (default: built-in)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help=(
        "evaluate the points on this dask.distributed scheduler (tcp://HOST:8786); its workers must be able "
        "to read the trace files at the same paths")),
) -> None:
    """Tune the decoder's parameters by Bayesian optimisation (mean CER_corr)."""
    from vkbd.decode.session import Session, SessionSpec
    from vkbd.errors import VkbdError
    from vkbd.tune.tuner import TuneConfig, tune

    if workers is not None and workers < 1:
        raise VkbdError(f"--workers must be at least 1, got {workers}")
    from vkbd.decode.decoder import SEARCH_DOMAINS

    if domain not in SEARCH_DOMAINS:
        raise VkbdError(f"--domain must be one of {', '.join(SEARCH_DOMAINS)}, got {domain!r}")
    from vkbd import provenance
    from vkbd.files import check_output

    check_output(output, "-o", [traces, eval_traces, layout], directory=True)
    lm_dir = str(lm) if lm else None
    lay, prov = provenance.traces_and_layout(traces, layout)
    spec = SessionSpec(traces=str(traces), lm_dir=lm_dir, layout=str(lay) if lay else None)
    made_from = {"traces": provenance.derived(traces, prov, lay, lm=str(Path(lm).resolve()) if lm else "built-in")}
    eval_spec = None
    if eval_traces:
        elay, eprov = provenance.traces_and_layout(eval_traces, layout)
        eval_spec = SessionSpec(traces=str(eval_traces), lm_dir=lm_dir, layout=str(elay) if elay else None)
        made_from["eval"] = provenance.derived(eval_traces, eprov, elay)
    # Load once here so bad traces / layouts / models fail fast with one line, before workers start.
    Session(spec)
    if eval_spec is not None:
        Session(eval_spec)
    cfg = TuneConfig(iterations=iterations, parallel=parallel, workers=workers, seed=seed,
                     baseline_random=baseline_random, resume=resume, domain=domain)
    log = lambda s: typer.echo(s, err=True)  # noqa: E731
    if scheduler is None:
        res = tune(spec, cfg, output, eval_spec, log=log, made_from=made_from)
    else:
        from vkbd.cluster import cluster_executor

        with cluster_executor(scheduler) as ex:
            res = tune(spec, cfg, output, eval_spec, log=log, executor_factory=lambda _workers: _Borrowed(ex),
                       made_from=made_from)
    s = res.timings
    typer.echo(f"best CER_corr {100 * res.best_cer_corr:.2f} % with {res.best.model_dump()} -> {output}/best.json")
    if "eval" in s:
        typer.echo(f"on {s['eval']['traces']}: tuned {100 * s['eval']['tuned_cer_corr']:.2f} %, "
                   f"default {100 * s['eval']['default_cer_corr']:.2f} %")
    if "random_baseline" in s:
        rb = s["random_baseline"]
        typer.echo(f"random baseline ({rb['n']} sets): best quarter mean {100 * rb['best_quarter_mean_cer_corr']:.2f} %, "
                   f"tuned wins {100 * rb['win_rate_vs_best_quarter']:.1f} % of pairwise comparisons")
