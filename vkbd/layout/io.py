"""Load and validate layout files: every problem becomes one line naming the file, key and number."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from vkbd.errors import VkbdError
from vkbd.layout.schema import Layout, mirror_layout
from vkbd.model.arm import ArmConfig


def _where(loc: tuple, data) -> str:
    """Turn a pydantic error location into words, naming the key by its label where possible."""
    parts = []
    node = data
    for item in loc:
        if isinstance(item, int) and isinstance(node, list) and 0 <= item < len(node):
            entry = node[item]
            label = entry.get("label") if isinstance(entry, dict) else None
            parts.append(f"[{item}]" + (f" (key {label!r})" if label is not None else ""))
            node = entry
        else:
            parts.append(f".{item}" if parts else str(item))
            node = node.get(item) if isinstance(node, dict) else None
    return "".join(parts)


def format_validation_error(exc: ValidationError, data, source: str) -> str:
    lines = []
    for err in exc.errors():
        msg = err["msg"].removeprefix("Value error, ")
        where = _where(tuple(err["loc"]), data)
        lines.append(f"{source}: {where + ': ' if where else ''}{msg}")
    return "\n".join(lines)


def check_reach(layout: Layout, arm: ArmConfig | None = None) -> list[str]:
    """Keys the right arm cannot reach, on the keyboard or on its mirror image (the left hand)."""
    arm = arm or ArmConfig()
    shoulder = np.asarray(arm.shoulder_offset_m)
    problems = []
    for lay, which in ((layout, ""), (mirror_layout(layout), " (mirrored, left hand)")):
        centres = lay.to_thorax(lay.centers())
        dist = np.linalg.norm(centres - shoulder, axis=1)
        for key, d in zip(lay.keys, dist):
            if d > arm.max_reach_m - 0.01:
                problems.append(f"key {key.label!r}{which} is {d:.3f} m from the shoulder, "
                                f"beyond the arm's reach of {arm.max_reach_m - 0.01:.3f} m")
    return problems


def parse_layout(data, source: str = "<layout>", check_arm_reach: bool = True) -> Layout:
    try:
        layout = Layout.model_validate(data)
    except ValidationError as exc:
        raise VkbdError(format_validation_error(exc, data, source)) from None
    if check_arm_reach:
        problems = check_reach(layout)
        if problems:
            raise VkbdError("\n".join(f"{source}: {p}" for p in problems))
    return layout


def load_layout(path: str | Path, check_arm_reach: bool = True) -> Layout:
    """Read a layout JSON file; raises VkbdError with one line per problem."""
    path = Path(path)
    if not path.is_file():
        raise VkbdError(f"{path}: layout file not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise VkbdError(f"{path}: not a UTF-8 text file") from None
    except json.JSONDecodeError as exc:
        raise VkbdError(f"{path}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    return parse_layout(data, str(path), check_arm_reach)


def default_layout() -> Layout:
    from vkbd.paths import default_layout_path

    return load_layout(default_layout_path())
