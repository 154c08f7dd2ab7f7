"""`vkbd simulate LAYOUT PHRASES`: typing traces, per-phrase metrics, a summary table, figures, video."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from vkbd.errors import VkbdError
from vkbd.simulate.options import (Condition, Hands, Lowercase, PolicyDir, Repeats, Seed, SkipUnsupported,
                                   check_counts, resolve_condition)


def _outputs(output: Path | None, phrases: Path, builtin: bool) -> tuple[Path, Path]:
    if output is None:
        output = Path("vkbd-demo") / "traces.csv" if builtin else phrases.with_name(phrases.stem + "-traces.csv")
    if output.suffix not in (".csv", ".parquet"):
        raise VkbdError(f"-o {output}: the traces file must end in .csv or .parquet")
    return output, output.with_name(output.stem + "-phrases" + output.suffix)


def write_table(df, path: Path) -> None:
    from vkbd.files import atomic_path

    with atomic_path(path) as tmp:
        if path.suffix == ".parquet":
            df.to_parquet(tmp, index=False)
        else:
            df.to_csv(tmp, index=False)


def simulate_command(
    layout: Optional[Path] = typer.Argument(None, help="layout JSON (default: the study keyboard)"),
    phrases: Optional[Path] = typer.Argument(None, help="one phrase per line (default: a small built-in list)"),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="traces .csv or .parquet (default: next to PHRASES)"),
    condition: Condition = None,
    policy: PolicyDir = None,
    hands: Hands = 2,
    repeats: Repeats = 1,
    seed: Seed = 0,
    lowercase: Lowercase = False,
    skip_unsupported: SkipUnsupported = False,
    workers: int = typer.Option(0, "--workers", help="processes (0: one per core)"),
    figures: Optional[Path] = typer.Option(None, "--figures", help="write figures (PNG + SVG) into this directory"),
    kde_word: str = typer.Option("ace", "--kde-word", help="word typed many times for the trajectory-density figure"),
    video: Optional[Path] = typer.Option(None, "--video", help="render the first phrase to this .mp4"),
) -> None:
    """Simulate people typing PHRASES on LAYOUT; writes per-touch traces and a per-phrase table."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from vkbd.layout import load_layout
    from vkbd.model.compile import check_condition
    from vkbd.model.reach import check_reach
    from vkbd.paths import default_layout_path, shipped_policy_dir
    from vkbd.policy.io import load_policy
    from vkbd.simulate.engine import SimConfig, n_characters, simulate
    from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases
    from vkbd import provenance
    from vkbd.files import check_output
    from vkbd.simulate.summary import add_timeouts, stall_warning, summary_table

    condition = resolve_condition(condition, policy)
    check_condition(condition)
    check_counts(hands, repeats, seed, workers)
    if video is not None and video.suffix != ".mp4":
        raise VkbdError(f"--video {video}: expected an .mp4 file name")
    layout_path = layout or default_layout_path()
    lay = load_layout(layout_path, checks=[check_reach])
    builtin = phrases is None
    phrases_path = BUILTIN_PHRASES if builtin else phrases
    traces_path, phrases_out = _outputs(output, phrases_path, builtin)
    inputs = [layout_path, phrases_path, policy]
    check_output(traces_path, "-o", inputs)
    check_output(phrases_out, "-o (its per-phrase table)", inputs)
    if figures is not None:
        from vkbd.simulate.engine import check_kde_word

        check_output(figures, "--figures", inputs, directory=True)
        check_kde_word(lay, kde_word)
    if video is not None:
        check_output(video, "--video", inputs)
    texts, _, warnings = read_phrases(phrases_path, lay, lowercase=lowercase, skip_unsupported=skip_unsupported)
    console = Console(stderr=True)
    for w in warnings:
        console.print(f"[yellow]warning:[/] {w}")
    policy_dir = policy or shipped_policy_dir(condition)
    pol = load_policy(policy_dir, condition)  # fail fast, before any work
    cfg = SimConfig(condition=condition, hands=hands, repeats=repeats, seed=seed, workers=workers)
    t0 = time.monotonic()
    total = n_characters(texts, repeats)
    done = [0]
    try:
        with Progress(TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TextColumn("characters"),
                      TimeElapsedColumn(), console=console) as progress:
            task = progress.add_task("characters", total=total)

            def advance(n: int) -> None:
                done[0] += n
                progress.advance(task, n)

            touches, table = simulate(lay, texts, pol, cfg, progress=advance)
    except KeyboardInterrupt:
        kept = [str(p) for p in (traces_path, phrases_out) if p.exists()]
        console.print(f"interrupted after {done[0]} of {total} characters ({time.monotonic() - t0:.1f} s): nothing "
                      f"was written" + (f"; {' and '.join(kept)} as they were" if kept else ""), highlight=False)
        raise typer.Exit(130)
    wall = time.monotonic() - t0
    prov = provenance.for_simulation(layout_path, lay.name, pol, seed)
    table = add_timeouts(table)
    write_table(provenance.stamp(touches, prov), traces_path)
    write_table(provenance.stamp(table, prov), phrases_out)
    Console().print(summary_table(table, touches, f"{lay.name}, {condition}, {hands} hand(s), policy {pol.name}"))
    from vkbd.intervals import unreliable_note

    note = unreliable_note(len(table))
    if note:
        console.print(f"[yellow]note:[/] {note}", highlight=False)
    warning = stall_warning(table, phrases_out)
    if warning:
        console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    typer.echo(f"wrote {traces_path} ({len(touches)} touches) and {phrases_out} ({len(table)} phrases) "
               f"in {wall:.1f} s ({len(table) / wall * 60:.0f} phrases/min)")
    if figures is not None:
        from vkbd.simulate.figures import write_figures

        for path in write_figures(lay, touches, table, figures, pol, kde_word=kde_word, seed=seed):
            typer.echo(f"wrote {path}")
    if video is not None:
        from vkbd.simulate.video import render_phrase

        render_phrase(lay, pol, texts[0], video, seed=seed)
        typer.echo(f"wrote {video}")
