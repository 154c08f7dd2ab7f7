"""The command-line options of every command that simulates phrases (`vkbd simulate`, `vkbd sweep`):
declared once, so both read and check them the same way."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from vkbd.errors import VkbdError

Condition = Annotated[Optional[str], typer.Option(
    "--condition", help="mid-air | surface (default: the condition the --policy was trained for, else mid-air)")]
PolicyDir = Annotated[Optional[Path], typer.Option(
    "--policy", help="policy directory (default: the shipped one for the condition)")]
Hands = Annotated[int, typer.Option("--hands", help="2: bimanual composite; 1: the right arm types everything")]
Repeats = Annotated[int, typer.Option("--repeats", help="simulate each phrase K times with different noise")]
Seed = Annotated[int, typer.Option("--seed", help="random seed: the same seed gives the same traces")]
Lowercase = Annotated[bool, typer.Option("--lowercase", help="fold phrases to lower case first")]
SkipUnsupported = Annotated[bool, typer.Option("--skip-unsupported", help="skip phrases the layout cannot type")]
# the dask set-up of the commands that run on a cluster (`vkbd sweep`, `vkbd compare`)
Scheduler = Annotated[Optional[str], typer.Option(
    "--scheduler", metavar="tcp://HOST:8786", help="existing dask scheduler (default: a LocalCluster)")]
Workers = Annotated[int, typer.Option("--workers", help="LocalCluster worker processes (0: one per core)")]


def resolve_condition(condition: str | None, policy: Path | None) -> str:
    """--condition as given; without it the condition the --policy was trained for (a surface policy needs no
    --condition surface beside it), or mid-air with the shipped policies."""
    if condition is not None:
        return condition
    if policy is None:
        return "mid-air"
    from vkbd.policy.io import read_metadata

    return read_metadata(policy)["condition"]


def check_counts(hands: int, repeats: int, seed: int = 0, workers: int = 0) -> None:
    """The numbers both commands take, checked before any work starts."""
    if hands not in (1, 2):
        raise VkbdError(f"--hands: expected 1 or 2, got {hands}")
    if repeats < 1:
        raise VkbdError(f"--repeats: expected at least 1, got {repeats}")
    if seed < 0:
        raise VkbdError(f"--seed: expected 0 or a positive integer, got {seed}")
    if workers < 0:
        raise VkbdError(f"--workers: expected 0 (one per core) or a positive count, got {workers}")
