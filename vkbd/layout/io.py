"""Load and validate layout files: every problem becomes one line naming the file, key and number."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from pydantic import ValidationError

from vkbd.errors import VkbdError
from vkbd.files import read_json
from vkbd.layout.schema import Key, Layout, RowBlock, structural_problems

# A check that needs more than the layout (the arm's reach: vkbd.model.reach.check_reach); one line per problem.
LayoutCheck = Callable[[Layout], list[str]]


def _where(loc: tuple) -> str:
    """A pydantic error location in words: `pose.position_m[0]`, `rows.pitch_m`."""
    parts = []
    for item in loc:
        parts.append(f"[{item}]" if isinstance(item, int) else (f".{item}" if parts else str(item)))
    return "".join(parts)


def format_validation_error(exc: ValidationError, source: str, prefix: str = "") -> str:
    lines = []
    for err in exc.errors():
        msg = err["msg"].removeprefix("Value error, ")
        where = prefix + _where(tuple(err["loc"]))
        for part in msg.splitlines():
            lines.append(f"{source}: {where + ': ' if where else ''}{part}")
    return "\n".join(lines)


def _key_entries(data: dict, source: str, problems: list[str]) -> list[tuple[str, object]]:
    """(where the user wrote it, key dict) for every key: the compact rows expanded, then `keys`."""
    entries: list[tuple[str, object]] = []
    rows = data.get("rows")
    if rows is not None:
        try:
            block = RowBlock.model_validate(rows)
        except ValidationError as exc:
            problems.extend(format_validation_error(exc, source, "rows.").splitlines())
        else:
            expanded = iter(block.expand())
            for r, row in enumerate(block.rows):
                labels = list(row.labels) if isinstance(row.labels, str) else row.labels
                for c, label in enumerate(labels):
                    entries.append((f"rows.rows[{r}].labels[{c}] (key {label!r})", next(expanded)))
    keys = data.get("keys", [])
    if isinstance(keys, list):
        for j, k in enumerate(keys):
            label = k.get("label") if isinstance(k, dict) else None
            entries.append((f"keys[{j}]" + (f" (key {label!r})" if label is not None else ""), k))
    return entries


def layout_problems(data, source: str) -> tuple[Layout | None, list[str]]:
    """Validate a layout document, collecting every problem (one line each) instead of the first."""
    if not isinstance(data, dict):
        return None, [f"{source}: expected a JSON object with name, pose and keys or rows"]
    problems: list[str] = []
    good = []
    invalid_labels = set()
    for where, entry in _key_entries(data, source, problems):
        try:
            good.append(Key.model_validate(entry))
        except ValidationError as exc:
            if isinstance(entry, dict) and isinstance(entry.get("label"), str):
                invalid_labels.add(entry["label"])
            for err in exc.errors():
                field = _where(tuple(err["loc"]))
                label = entry.get("label") if isinstance(entry, dict) else None
                msg = err["msg"].removeprefix("Value error, ").removeprefix(f"key {label!r}: ")
                problems.append(f"{source}: {where}{'.' + field if field else ''}: {msg}")
    rest = {k: v for k, v in data.items() if k not in ("rows", "keys")}
    if "keys" in data and not isinstance(data["keys"], list):
        problems.append(f"{source}: keys: expected a list of keys")
    problems += [f"{source}: {p}" for p in structural_problems(good, invalid_labels)]
    try:
        Layout.model_validate({**rest, "keys": [k.model_dump() for k in good]})
    except ValidationError as exc:
        for err in exc.errors():
            if err["loc"]:  # the layout-wide checks (loc ()) were just run on the valid keys
                msg = err["msg"].removeprefix("Value error, ")
                problems.append(f"{source}: {_where(tuple(err['loc']))}: {msg}")
    if problems:
        return None, problems
    return Layout.model_validate(data), []


def parse_layout(data, source: str = "<layout>", checks: Sequence[LayoutCheck] = ()) -> Layout:
    """Validate a layout (every problem, one line each), then run `checks` on it. The layers above pass in
    what needs their knowledge (the arm's reach), so that loading a layout imports nothing of theirs."""
    layout, problems = layout_problems(data, source)
    if layout is not None:
        problems = [f"{source}: {p}" for check in checks for p in check(layout)]
    if problems:
        raise VkbdError("\n".join(problems))
    return layout  # type: ignore[return-value]


def load_layout(path: str | Path, checks: Sequence[LayoutCheck] = ()) -> Layout:
    """Read a layout JSON file; raises VkbdError with one line per problem."""
    data = read_json(path, "layout file")
    return parse_layout(data, str(path), checks)


def default_layout() -> Layout:
    from vkbd.paths import default_layout_path

    return load_layout(default_layout_path())
