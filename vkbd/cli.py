"""The `vkbd` command line: one Typer app, one sub-module per pipeline stage.

Every `VkbdError` (bad input) becomes one line on stderr and exit code 2, no traceback.
"""

from __future__ import annotations

import sys

import typer
from typer.core import TyperGroup

from vkbd.errors import VkbdError


def report_error(exc: VkbdError) -> None:
    for line in str(exc).splitlines() or [type(exc).__name__]:  # one line per problem
        typer.echo(f"vkbd: error: {line}", err=True)


class _Group(TyperGroup):
    """The root command group: a `VkbdError` from any command becomes its lines on stderr and exit code 2,
    the same in the console script and under click's test runner."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except VkbdError as exc:
            report_error(exc)
            ctx.exit(exc.exit_code)


app = typer.Typer(
    cls=_Group,
    help="Simulate virtual-keyboard typing with an RL-controlled biomechanical arm.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # usage errors as plain click lines ("Error: ..."), not multi-line boxes
    add_completion=False,
)


def _register() -> None:
    # Imported here so `vkbd --help` stays fast and each stage owns its own commands.
    from vkbd.layout.cli import layout_app
    from vkbd.train.cli import TrainCommand, train_command
    from vkbd.simulate.cli import simulate_command
    from vkbd.score.cli import score_command
    from vkbd.tune.cli import tune_app
    from vkbd.decode.cli import decode_command
    from vkbd.lm.cli import lm_app
    from vkbd.sweep.cli import sweep_command
    from vkbd.compare.cli import compare_command

    app.add_typer(layout_app, name="layout", help="Validate, compile (to MJCF) and draw keyboard layouts.")
    app.command("train", cls=TrainCommand, help="Train a typing policy (SAC, two-stage curriculum).")(train_command)
    app.command("simulate", help="Simulate typing phrases on a layout; write traces and metrics.")(simulate_command)
    app.command("score", help="Compare simulated typing with user data (z-scores).")(score_command)
    app.add_typer(tune_app, name="tune", help="Tune decoder parameters by Bayesian optimisation.")
    app.command("decode", help="Decode touch traces into text with the map-based decoder.")(decode_command)
    app.add_typer(lm_app, name="lm", help="Build the language models the decoder uses.")
    app.command("sweep", help="Sweep key size, distance and tilt; simulate each variant (dask).")(sweep_command)
    app.command("compare", help="Is keyboard B better than A? Paired differences, verdicts, report (dask).")(compare_command)


_register()


def main() -> None:
    """Console-script entry point: bad input -> one line on stderr, exit code 2."""
    try:
        app()
    except VkbdError as exc:  # raised outside a command (option parsing callbacks)
        report_error(exc)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        typer.echo("vkbd: interrupted", err=True)
        sys.exit(130)
