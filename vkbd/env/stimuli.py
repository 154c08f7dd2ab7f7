"""What the agent is asked to type: random key strings (stage 1) or corpus passages (stage 2)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from vkbd.env.core import Job
from vkbd.errors import VkbdError
from vkbd.layout.schema import Layout

BUILTIN_CORPUS = Path(__file__).resolve().parent.parent / "data" / "builtin_corpus.txt"


def normalise_text(text: str, layout: Layout) -> str:
    """Lower-case, blanks for any whitespace run, drop characters the layout cannot type."""
    chars = layout.chars
    text = re.sub(r"\s+", " ", text.lower())
    kept = "".join(c for c in text if c in chars)
    return re.sub(r" +", " ", kept).strip()


def load_corpus(path: str | Path | None, layout: Layout) -> str:
    path = Path(path) if path else BUILTIN_CORPUS
    if not path.is_file():
        raise VkbdError(f"{path}: corpus file not found")
    try:
        raw = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise VkbdError(f"{path}: not a UTF-8 text file") from None
    text = normalise_text(raw, layout)
    if len(text) < 200:
        raise VkbdError(f"{path}: corpus has only {len(text)} typable characters (need at least 200)")
    return text


class RandomKeys:
    """Stage 1: 40-80 labels drawn uniformly over the layout's keys."""

    def __init__(self, layout: Layout, length=(40, 80)):
        self.n_keys = len(layout.keys)
        self.length = length

    def sample(self, rng: np.random.Generator, slot: int = 0) -> Job:
        n = int(rng.integers(self.length[0], self.length[1] + 1))
        return Job(rng.integers(0, self.n_keys, size=n))


class CorpusPassages:
    """Stage 2: passages of a corpus (by default 20-100 characters, the paper's), starting at a word."""

    def __init__(self, layout: Layout, text: str, length=(20, 100)):
        self.text = text
        self.length = length
        self.label_index = {k.char: i for i, k in enumerate(layout.keys)}
        self.word_starts = np.array([0] + [m.end() for m in re.finditer(" ", text)][:-1])

    def sample(self, rng: np.random.Generator, slot: int = 0) -> Job:
        n = int(rng.integers(self.length[0], self.length[1] + 1))
        start = int(rng.choice(self.word_starts[self.word_starts < max(1, len(self.text) - n)]))
        passage = self.text[start:start + n].strip() or self.text[:n]
        return Job(np.array([self.label_index[c] for c in passage]))


class JobQueue:
    """Given key-index sequences (jobs), served in order to whichever slot asks (simulation).

    `seeds[j]` (if given) reseeds the slot that types job j, so a job's randomness is its own.
    """

    def __init__(self, sequences: list[np.ndarray], seeds: list | None = None):
        self.sequences = list(sequences)
        self.seeds = list(seeds) if seeds is not None else [None] * len(self.sequences)
        self.next = 0

    def sample(self, rng: np.random.Generator, slot: int = 0) -> Job | None:
        if self.next >= len(self.sequences):
            return None
        self.next += 1
        return Job(self.sequences[self.next - 1], self.seeds[self.next - 1])
