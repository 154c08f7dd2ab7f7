"""`vkbd compare A.json B.json [C.json …] PHRASES`: is keyboard B better than A for people?"""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from vkbd.errors import VkbdError
from vkbd.simulate.options import Hands, Lowercase, Repeats, Scheduler, Seed, Workers

OUTPUTS = ("phrases.csv", "summary.csv", "keys.csv", "compare.json", "report.html")


def compare_command(
    files: List[Path] = typer.Argument(..., metavar="A.json B.json [C.json …] PHRASES",
                                       help="two or more layouts (the first is the baseline), then the phrases file"),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="output directory (default: compare-A-B…, from the layout files)"),
    condition: str = typer.Option("mid-air", "--condition", help="mid-air | surface | both"),
    policy: Optional[List[Path]] = typer.Option(
        None, "--policy", help="policy directory (default: the shipped one); with --condition both, one per "
                               "condition (repeat --policy)"),
    repeats: Repeats = 1,
    hands: Hands = 2,
    seed: Seed = 0,
    lowercase: Lowercase = False,
    bootstrap: int = typer.Option(2000, "--bootstrap", help="bootstrap resamples of the paired 95 % intervals"),
    scheduler: Scheduler = None,
    workers: Workers = 0,
    shard_size: int = typer.Option(32, "--shard-size", help="phrases per task"),
) -> None:
    """Simulate PHRASES on every keyboard with the same per-phrase noise; paired differences from the
    first keyboard, one verdict line per keyboard, CSV/JSON and an HTML report."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from vkbd.cluster import cluster_client
    from vkbd.compare.analysis import analyse
    from vkbd.compare.figures import build_figures
    from vkbd.compare.plan import CompareConfig, plan_compare
    from vkbd.compare.report import phrases_csv, provenances, to_html, to_json
    from vkbd.compare.runner import run_plan
    from vkbd.files import atomic_write, check_output

    if len(files) < 3:
        raise VkbdError(f"expected at least two layouts and a phrases file, got {len(files)} argument(s)")
    *layouts, phrases = files
    if phrases.suffix == ".json":
        raise VkbdError(f"{phrases}: the last argument is the phrases file (one phrase per line), not a layout")
    if scheduler is not None and workers:
        raise VkbdError("--workers: not used with --scheduler (the cluster has its own workers)")
    out_dir = output or Path("compare-" + "-".join(p.stem for p in layouts))
    inputs = [*layouts, phrases, *(policy or [])]
    check_output(out_dir, "-o", inputs, directory=True)
    for name in OUTPUTS:
        check_output(out_dir / name, "-o", inputs)
    cfg = CompareConfig(layouts=tuple(layouts), phrases=phrases, condition=condition, policies=tuple(policy or ()),
                        repeats=repeats, hands=hands, seed=seed, lowercase=lowercase, shard_size=shard_size,
                        bootstrap=bootstrap)
    plan = plan_compare(cfg)
    err = Console(stderr=True, soft_wrap=True)
    for note in plan.notes:
        err.print(f"[yellow]note:[/] {note}", highlight=False)
    if plan.excluded:
        err.print(f"[yellow]not compared:[/] {len(plan.excluded)} phrase(s) that not every keyboard can type "
                  f"(first: line {plan.excluded[0]['line']}, {plan.excluded[0]['reason']}); listed in "
                  f"{out_dir}/compare.json and the report", highlight=False)
    total = sum(len(t.items) for t in plan.tasks)
    err.print(f"{len(plan.keyboards)} keyboards x {len(plan.phrases)} phrase(s) x {repeats} repeat(s) x "
              f"{len(plan.conditions)} condition(s): {len(plan.tasks)} task(s)", highlight=False)
    t0 = time.monotonic()
    with cluster_client(scheduler, workers) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        with Progress(TextColumn(f"simulating on {n_workers} worker(s)"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err) as progress:
            bar = progress.add_task("phrases", total=total)

            def retry(task_id, attempt, error):
                from vkbd.sweep.runner import describe_error

                progress.console.print(f"[yellow]retrying[/] {task_id} (attempt {attempt} failed: "
                                       f"{describe_error(error)})", highlight=False)

            results, failures = run_plan(client, plan, progress=lambda n: progress.advance(bar, n), on_retry=retry)
    wall = time.monotonic() - t0
    cmp = analyse(plan, results, failures)
    prov = provenances(cmp)
    outputs = {"phrases.csv": phrases_csv(cmp, prov), "summary.csv": cmp.summary.to_csv(index=False),
               "keys.csv": cmp.keys.to_csv(index=False), "compare.json": to_json(cmp, prov),
               "report.html": to_html(cmp, prov, build_figures(cmp))}
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, text in outputs.items():
        with atomic_write(out_dir / name, "w") as fh:
            fh.write(text)
    _print_summary(cmp)
    typer.echo(f"simulated {total} phrase(s) in {wall:.1f} s; wrote {', '.join(OUTPUTS)} in {out_dir}")
    for line in cmp.verdicts:
        typer.echo(line)
    if failures:
        for f in failures:
            err.print(f"[red]failed:[/] {f['task']} after {f['attempts']} attempts: {f['error']}", highlight=False)
        err.print(f"{len(failures)} task(s) failed; their phrases are listed as not compared", highlight=False)
        raise typer.Exit(1)


def _print_summary(cmp) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from vkbd.compare.report import SUMMARY_HEAD, summary_cells

    table = Table(title=escape(f"paired differences from {cmp.plan.keyboards[0].label}"))
    for i, h in enumerate(SUMMARY_HEAD):
        table.add_column(escape(h), justify="left" if i < 3 else "right")
    for r in cmp.summary.itertuples():
        table.add_row(*(escape(c) for c in summary_cells(r)))
    Console(width=160).print(table)
