"""Where data lives: shipped layouts and policies (in a wheel and in a source checkout), and the user's cache."""

from __future__ import annotations

import os
from pathlib import Path


_PKG = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    installed = _PKG / "_data" / name  # wheel: force-included by pyproject
    if installed.is_dir():
        return installed
    return _PKG.parent / name  # source checkout / editable install


def layouts_dir() -> Path:
    return _data_dir("layouts")


def policies_dir() -> Path:
    return _data_dir("policies")


# The study keyboard as a VR keyboard that tracks the index fingertip detects presses (docs/layouts.md).
DEFAULT_LAYOUT_NAME = "dudley2019-hex-fingertip"


def default_layout_path() -> Path:
    return layouts_dir() / f"{DEFAULT_LAYOUT_NAME}.json"


def shipped_policy_dir(condition: str) -> Path:
    return policies_dir() / condition


def cache_dir() -> Path:
    """Per-user cache (XDG), e.g. for language models built on first use."""
    base = os.environ.get("VKBD_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    path = Path(base) / "vkbd" if not os.environ.get("VKBD_CACHE_DIR") else Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path
