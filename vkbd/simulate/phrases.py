"""Read phrase files, with errors that name the line and the offending characters."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from vkbd.errors import VkbdError
from vkbd.layout.schema import Layout

BUILTIN_PHRASES = Path(__file__).resolve().parent.parent / "data" / "phrases.txt"


def phrase_lines(path: str | Path, lowercase: bool = False) -> list[tuple[int, str]]:
    """(1-based line number, phrase) of every non-blank line, whitespace collapsed; no layout checks."""
    path = Path(path)
    if not path.is_file():
        raise VkbdError(f"{path}: phrases file not found")
    raw = path.read_bytes()
    if b"\x00" in raw:
        raise VkbdError(f"{path}: binary file (NUL bytes), expected one phrase per line of UTF-8 text")
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark (Windows editors) is not part of the first phrase
    except UnicodeDecodeError as exc:
        raise VkbdError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        phrase = " ".join(line.split())
        if lowercase:
            phrase = phrase.lower()
        if phrase:
            out.append((n, phrase))
    return out


def read_phrases(path: str | Path, layout: Layout, lowercase: bool = False,
                 skip_unsupported: bool = False) -> tuple[list[str], list[int], list[str]]:
    """Returns (phrases, their 1-based line numbers, warnings). Blank lines are ignored."""
    path = Path(path)
    chars = layout.chars
    phrases, lines, bad = [], [], defaultdict(list)
    skipped = 0
    for n, phrase in phrase_lines(path, lowercase):
        unsupported = sorted({c for c in phrase if c not in chars})
        if unsupported:
            for c in unsupported:
                bad[c].append(n)
            skipped += 1
            continue
        phrases.append(phrase)
        lines.append(n)
    warnings = []
    if bad and not skip_unsupported:
        parts = [f"{c!r} (line{'s' if len(v) > 1 else ''} {_ranges(v)})" for c, v in sorted(bad.items())]
        hint = " (use --lowercase to fold case, or --skip-unsupported)"
        raise VkbdError(f"{path}: characters the layout '{layout.name}' cannot type: {', '.join(parts)}{hint}")
    if bad:
        warnings.append(f"{path}: skipped {skipped} phrase(s) with characters the layout cannot type: "
                        + ", ".join(repr(c) for c in sorted(bad)))
    if not phrases:
        raise VkbdError(f"{path}: no phrases to simulate" + (" (all were skipped)" if bad else " (the file is empty)"))
    return phrases, lines, warnings


def _ranges(lines: list[int], limit: int = 12) -> str:
    shown = ", ".join(map(str, lines[:limit]))
    return shown + (f", … ({len(lines)} in all)" if len(lines) > limit else "")
