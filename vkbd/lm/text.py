"""Turning plain text into what our models see: lowercase words of letters and apostrophes.

The keyboards have no shift key, so case is dropped; words are split where the decoder splits them
(blanks and the delimiters , . ? !), sentences at . ? ! and blank lines.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Iterator

from vkbd.errors import VkbdError

WORD_RE = re.compile(r"[a-z]+(?:'[a-z]+)*")
_SENT_SPLIT = re.compile(r"[.?!]+|\n\s*\n")
_APOSTROPHES = str.maketrans({"\u2019": "'", "\u2018": "'", "`": "'"})


def normalise(text: str) -> str:
    return text.translate(_APOSTROPHES).lower()


def words(text: str) -> list[str]:
    return WORD_RE.findall(normalise(text))


def sentences(text: str) -> Iterator[list[str]]:
    """Word lists per sentence (empty ones dropped)."""
    for chunk in _SENT_SPLIT.split(normalise(text)):
        toks = WORD_RE.findall(chunk)
        if toks:
            yield toks


def read_corpus(path: str | Path) -> str:
    path = Path(path)
    if not path.is_file():
        raise VkbdError(f"{path}: corpus file not found")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # as layouts and phrases: UTF-8 or refused
    except UnicodeDecodeError as exc:
        raise VkbdError(f"{path}: corpus is not UTF-8 text (byte {exc.start}); convert it, e.g. "
                        f"iconv -f latin1 -t utf-8") from None
    except OSError as exc:
        raise VkbdError(f"{path}: cannot read corpus: {exc.strerror}") from None
    if not WORD_RE.search(normalise(text)):
        raise VkbdError(f"{path}: corpus has no words (letters a-z)")
    return text
