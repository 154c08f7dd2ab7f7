"""`vkbd score MODEL_TRACES --users USERS.csv | --reference NAME`: place the model among real users."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from pydantic import ValidationError

from vkbd.errors import VkbdError
from vkbd.files import atomic_write
from vkbd.paths import default_layout_path


def _check_outputs(out_dir: Path | None, report: Path | None, inputs) -> None:
    """Refuse impossible output paths before reading anything, so nothing is half written."""
    from vkbd.files import check_output

    if out_dir is not None:
        check_output(out_dir, "-o", inputs, directory=True)
        for name in ("score.csv", "score.json"):
            check_output(out_dir / name, "-o", inputs)
    if report is not None:
        check_output(report, "--report", inputs)
        if report.is_dir():
            raise VkbdError(f"--report {report}: is a directory; give a file name such as report.html")
        if report.suffix.lower() not in (".html", ".htm"):
            raise VkbdError(f"--report {report}: the report is HTML; give a name ending in .html")


def _print_table(result) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from vkbd.score.report import DERIVED_NOTE, TABLE_HEAD, design_summary, table_cells

    table = Table(title="Model vs users (z = (model − mean) / std, eq. 7)")
    for i, h in enumerate(TABLE_HEAD):
        table.add_column(h, justify="left" if i < 3 else "right")
    for r in result.rows:
        table.add_row(*(escape(c) for c in table_cells(r)))  # 'IKI [ms]' is not markup
    console = Console(width=160)
    console.print(table)
    if any(r.users_std_derived for r in result.rows):
        console.print(escape(DERIVED_NOTE))
    console.print(escape(design_summary(result)[2]), highlight=False)


def score_command(
    model_traces: Annotated[Path, typer.Argument(help="Model traces: per-touch CSV from `vkbd simulate` "
                                                       "(or its per-phrase table).", show_default=False)],
    users: Annotated[Optional[Path], typer.Option("--users", metavar="USERS.csv", help="User data CSV, per touch or per phrase "
                                                   "(see docs/traces.md).")] = None,
    reference: Annotated[Optional[list[str]], typer.Option(
        "--reference", metavar="NAME", help="Built-in published users instead of --users: dudley2019-mid-air, "
                            "dudley2019-surface (repeatable with --by condition).")] = None,
    by: Annotated[str, typer.Option("--by", help="Score each condition separately: 'condition' "
                                                 "(or 'none').")] = "none",
    users_format: Annotated[str, typer.Option(
        "--users-format", help="auto: per touch or per phrase, told by the columns (docs/traces.md); keystrokes: a "
                               "tab-separated per-keystroke log (Dhakal et al. 2018 style).")] = "auto",
    users_condition: Annotated[Optional[str], typer.Option(
        "--users-condition", metavar="NAME", help="Condition of user data that has no condition column "
                                                  "(default: labelled '(no condition)').")] = None,
    mapping: Annotated[Optional[list[str]], typer.Option(
        "--map", metavar="NEW=OLD", help="Rename a user-data column, NEW=OLD (e.g. participant=PARTICIPANT_ID); repeatable.")] = None,
    out_dir: Annotated[Optional[Path], typer.Option("-o", "--out", help="Write score.csv, score.json and the "
                                                    "figures (PNG) into this directory.")] = None,
    report: Annotated[Optional[Path], typer.Option("--report", help="Write one self-contained HTML report.")] = None,
    layout: Annotated[Optional[Path], typer.Option(
        "--layout", help="Layout JSON of the model traces (default: the one they record, else the shipped "
                         f"{default_layout_path().stem}); must be the recorded file when they record one.")] = None,
    bootstrap: Annotated[int, typer.Option("--bootstrap", help="Bootstrap resamples for the model mean's "
                                                               "95 % interval.")] = 2000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the bootstrap.")] = 0,
) -> None:
    """Compare simulated typing with user data: z-scores, percentiles, figures and an HTML report."""
    from vkbd.score.core import ScoreConfig, run_score
    from vkbd.score.report import to_csv, to_html, to_json

    if by not in ("none", "condition"):
        raise VkbdError(f"--by {by!r}: expected 'condition' or 'none'")
    try:
        cfg = ScoreConfig(model_traces=model_traces, users=users, users_format=users_format,
                          users_condition=users_condition, references=reference or [], by=by,
                          mapping=mapping or [], layout=layout, bootstrap=bootstrap, seed=seed,
                          figures=out_dir is not None or report is not None)
    except ValidationError as exc:
        # the option as typed: ScoreConfig's users_format is --users-format
        raise VkbdError("\n".join(f"--{'.'.join(map(str, e['loc'])).replace('_', '-')}: "
                                  f"{e['msg'].removeprefix('Value error, ')}" for e in exc.errors())) from None
    _check_outputs(out_dir, report, [model_traces, users, layout])
    result = run_score(cfg)
    # Everything is computed: now render all outputs (in memory), then write them.
    outputs: dict[Path, str | bytes] = {}
    if out_dir is not None:
        outputs[out_dir / "score.csv"] = to_csv(result)
        outputs[out_dir / "score.json"] = to_json(result)
        for name, (_, png) in result.figures.items():
            outputs[out_dir / name] = png
    if report is not None:
        outputs[report] = to_html(result)
    for w in result.warnings:
        typer.echo(f"vkbd: warning: {w}", err=True)
    _print_table(result)
    for path, content in outputs.items():
        with atomic_write(path, "wb") as fh:
            fh.write(content if isinstance(content, bytes) else content.encode("utf-8"))
    for path in outputs:
        typer.echo(f"wrote {path}", err=True)
