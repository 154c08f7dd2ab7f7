"""`vkbd sweep LAYOUT PHRASES --param ...`: simulate every design variant of a grid on dask."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from vkbd.errors import VkbdError
from vkbd.simulate.options import (Condition, Hands, Lowercase, PolicyDir, Repeats, Scheduler, Seed, SkipUnsupported,
                                   Workers, resolve_condition)


def sweep_command(
    layout: Path = typer.Argument(..., help="base layout JSON; each grid point is a variant of it"),
    phrases: Path = typer.Argument(..., help="one phrase per line"),
    param: Optional[List[str]] = typer.Option(
        None, "--param", metavar="NAME=START:STOP:STEP",
        help="swept parameter (repeatable): key_scale, key_size, tilt_deg or distance_m; START:STOP:STEP (stop "
             "included), A,B,C or one value"),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="output directory (default: sweep-LAYOUT)"),
    condition: Condition = None,
    policy: PolicyDir = None,
    repeats: Repeats = 1,
    hands: Hands = 2,
    seed: Seed = 0,
    decoder_params: Optional[Path] = typer.Option(
        None, "--decoder-params", metavar="P.json", help="also decode the touches and report CER_corr"),
    scheduler: Scheduler = None,
    workers: Workers = 0,
    shard_size: int = typer.Option(8, "--shard-size", help="phrases per task"),
    resume: bool = typer.Option(False, "--resume", help="continue the sweep in -o from its finished tasks"),
    lowercase: Lowercase = False,
    skip_unsupported: SkipUnsupported = False,
) -> None:
    """Simulate PHRASES on every variant of LAYOUT in the grid; writes a tidy CSV, plots, a recommendation."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from vkbd.cluster import cluster_client
    from vkbd.sweep.grid import parse_params
    from vkbd.sweep.report import write_report
    from vkbd.sweep.runner import SweepConfig, open_output, plan_sweep, run_tasks

    from vkbd.simulate.options import check_counts

    check_counts(hands, repeats, seed, workers)
    condition = resolve_condition(condition, policy)
    specs = parse_params(param)
    if scheduler is not None and workers:
        raise VkbdError("--workers: not used with --scheduler (the cluster has its own workers)")
    out_dir = output or Path(f"sweep-{layout.stem}")
    from vkbd.files import check_output

    check_output(out_dir, "-o", [layout, phrases, policy, decoder_params], directory=True)
    cfg = SweepConfig(layout=layout, phrases=phrases, params=tuple(specs), out_dir=out_dir, condition=condition,
                      policy=policy, repeats=repeats, hands=hands, seed=seed, shard_size=shard_size,
                      decoder_params=decoder_params, lowercase=lowercase, skip_unsupported=skip_unsupported,
                      resume=resume)
    plan = plan_sweep(cfg)
    err = Console(stderr=True, soft_wrap=True)  # long lines stay whole (and greppable)
    for w in plan.warnings:
        err.print(f"[yellow]warning:[/] {w}", highlight=False)
    for v in plan.variants:
        if not v.reachable:
            err.print(f"[yellow]unreachable:[/] {v.point.label}: {v.problems[0]}"
                      + (f" (+{len(v.problems) - 1} more)" if len(v.problems) > 1 else ""), highlight=False)
    records = open_output(plan)
    todo = [t for t in plan.tasks if t.task_id not in records]
    n_reach = sum(v.reachable for v in plan.variants)
    err.print(f"{len(plan.points)} grid point(s) ({n_reach} reachable) x {len(plan.phrases)} phrase(s) x "
              f"{repeats} repeat(s): {len(plan.tasks)} task(s)"
              + (f", {len(records)} already finished (--resume)" if resume else ""), highlight=False)
    t0 = time.monotonic()
    if todo:
        with cluster_client(scheduler, workers) as client:
            n_workers = len(client.scheduler_info().get("workers", {}))
            with Progress(TextColumn(f"simulating on {n_workers} worker(s)"), BarColumn(), MofNCompleteColumn(),
                          TimeElapsedColumn(), console=err) as progress:
                bar = progress.add_task("tasks", total=len(plan.tasks), completed=len(records))

                def retry(task_id, attempt, error):
                    from vkbd.sweep.runner import describe_error

                    progress.console.print(f"[yellow]retrying[/] {task_id} (attempt {attempt} failed: "
                                           f"{describe_error(error)})", highlight=False)

                run_tasks(client, plan, records, progress=lambda _: progress.advance(bar), on_retry=retry)
    wall = time.monotonic() - t0
    report = write_report(plan, records)
    _print_summary(plan, report)
    ran = {t.task_id for t in todo}
    done = sum(len(r["rows"]) for r in records.values() if r["status"] == "ok" and r["task"] in ran)
    if todo:
        typer.echo(f"simulated {done} phrase(s) in {wall:.1f} s ({done / wall * 60:.0f} phrases/min)")
    typer.echo(f"wrote {out_dir}/summary.csv, phrases.csv, recommendation.txt and "
               f"{sum(1 for f in report.files if f.suffix == '.png')} plot(s) in {out_dir}/plots")
    typer.echo(report.recommendation)
    failed = [r for r in records.values() if r["status"] == "failed"]
    if failed:
        for r in failed:
            err.print(f"[red]failed:[/] {r['task']} after {r['attempts']} attempts: {r['error']}", highlight=False)
        err.print(f"{len(failed)} task(s) failed; their grid points are marked in summary.csv. "
                  f"Run again with --resume -o {out_dir} to retry them.", highlight=False)
        raise typer.Exit(1)


def _print_summary(plan, report) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    s = report.summary
    metrics = list(dict.fromkeys(s.metric))
    table = Table(title=escape(f"{plan.base_name}, {plan.cfg.condition}, policy {plan.policy_name}"))
    for name in plan.param_names:
        table.add_column(name, justify="right")
    for m in metrics:
        table.add_column(escape(f"{m} [95% CI]"), justify="right")
    table.add_column("status")
    for point, g in s.groupby("point", sort=True):
        g = g.set_index("metric")
        cells = [f"{plan.points[point].as_dict[n]:g}" for n in plan.param_names]
        for m in metrics:
            r = g.loc[m]
            cells.append("–" if r["mean"] != r["mean"] else escape(f"{r['mean']:.1f} [{r.ci95_low:.1f}, {r.ci95_high:.1f}]"))
        st = g.iloc[0].status
        v = next(v for v in plan.variants if v.point.index == point)
        short = f"{st} ({len(v.problems)} problem(s), see summary.csv)" if st == "unreachable" else st
        cells.append(escape(short if st in ("ok", "unreachable") else f"{st}: {g.iloc[0].note}"[:60]))
        table.add_row(*cells)
    Console().print(table)
    from vkbd.intervals import unreliable_note

    counted = s[s.status.isin(["ok", "partial"])]
    note = unreliable_note(int(counted["n"].min())) if len(counted) else None
    if note:
        Console(stderr=True, soft_wrap=True).print(f"[yellow]note:[/] {note}", highlight=False)
