"""Interpolated n-gram language models (Kneser-Ney or Witten-Bell), stored as ARPA.

Our own implementation rather than kenlm: the decoder's access pattern is (a) the character model
queried once per lexicon-trie node when the trie is compiled (then never again) and (b) ~20 word-model
queries per decoded word; a Python dict lookup (~1 µs) is plenty for both, and it avoids a C++ build
and a compiled dependency. ARPA is the standard text format, so kenlm/SRILM can read what we write.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal, Sequence

from vkbd.errors import VkbdError
from vkbd.files import atomic_write

BOS, EOS, UNK = "<s>", "</s>", "<unk>"
LN10 = math.log(10.0)
Smoothing = Literal["kneser-ney", "witten-bell"]


def count_ngrams(sentences: Iterable[Sequence[str]], order: int, weights: Iterable[float] | None = None
                 ) -> list[dict[tuple[str, ...], float]]:
    """Raw counts of every 1..order-gram of `<s> tokens </s>` (no repeated <s> padding, ARPA style)."""
    counts: list[dict[tuple[str, ...], float]] = [defaultdict(float) for _ in range(order)]
    weights_iter = iter(weights) if weights is not None else None
    for sent in sentences:
        w = next(weights_iter) if weights_iter is not None else 1.0
        toks = (BOS, *sent, EOS)
        n = len(toks)
        for i in range(n):
            for k in range(1, order + 1):
                if i + k > n:
                    break
                gram = toks[i:i + k]
                if gram == (BOS,):
                    continue
                counts[k - 1][gram] += w
    return [dict(c) for c in counts]


def _discount(counts: dict[tuple[str, ...], float]) -> float:
    """Ney's estimate D = n1 / (n1 + 2 n2) from counts-of-counts; 0.75 if the data cannot tell."""
    n1 = sum(1 for c in counts.values() if round(c) == 1)
    n2 = sum(1 for c in counts.values() if round(c) == 2)
    if n1 == 0 or n2 == 0:
        return 0.75
    return min(max(n1 / (n1 + 2.0 * n2), 0.1), 0.95)


@dataclass
class NgramLM:
    """An interpolated back-off model: `probs[k]` maps (k+1)-grams to (ln p, ln back-off weight)."""

    order: int
    probs: list[dict[tuple[str, ...], tuple[float, float]]] = field(default_factory=list)

    @property
    def vocab(self) -> list[str]:
        return [g[0] for g in self.probs[0] if g[0] not in (BOS, EOS, UNK)]

    def logprob(self, context: Sequence[str], token: str) -> float:
        """ln P(token | context), ARPA back-off; unknown tokens score as <unk>."""
        probs = self.probs
        if (token,) not in probs[0]:
            token = UNK
        ctx = tuple(context[-(self.order - 1):]) if self.order > 1 else ()
        bow = 0.0
        for start in range(len(ctx) + 1):
            h = ctx[start:]
            entry = probs[len(h)].get(h + (token,))
            if entry is not None:
                return bow + entry[0]
            if h:
                hb = probs[len(h) - 1].get(h)
                if hb is not None:
                    bow += hb[1]
        return bow + probs[0].get((UNK,), (-99.0 * LN10, 0.0))[0]

    def sentence_logprob(self, tokens: Sequence[str]) -> float:
        toks = [BOS, *tokens, EOS]
        return sum(self.logprob(toks[:i], toks[i]) for i in range(1, len(toks)))

    def perplexity(self, sentences: Iterable[Sequence[str]]) -> tuple[float, int, int]:
        """(perplexity, tokens, out-of-vocabulary tokens) over sentences, `</s>` counted as a token and
        an unknown word scored as `<unk>` (so models with different vocabularies are compared with
        their OOV rates beside)."""
        total, n, oov = 0.0, 0, 0
        for sent in sentences:
            total += self.sentence_logprob(sent)
            n += len(sent) + 1
            oov += sum(1 for w in sent if (w,) not in self.probs[0])
        if n == 0:
            raise VkbdError("perplexity: the text has no words")
        return math.exp(-total / n), n, oov

    # --- storage ---------------------------------------------------------------------------------
    def write_arpa(self, path: str | Path) -> None:
        """Write the standard ARPA text format (log10), via temp file + rename."""
        with atomic_write(path) as fh:
            fh.write("\\data\\\n")
            for k, table in enumerate(self.probs):
                fh.write(f"ngram {k + 1}={len(table)}\n")
            for k, table in enumerate(self.probs):
                fh.write(f"\n\\{k + 1}-grams:\n")
                last = k == self.order - 1
                for gram, (lp, bow) in table.items():
                    line = f"{lp / LN10:.6f}\t{' '.join(gram)}"
                    if not last and bow != 0.0:
                        line += f"\t{bow / LN10:.6f}"
                    fh.write(line + "\n")
            fh.write("\n\\end\\\n")

    @classmethod
    def read_arpa(cls, path: str | Path) -> "NgramLM":
        """Parse an ARPA file (ours or kenlm/SRILM's); never executes anything from the file."""
        path = Path(path)
        if not path.is_file():
            raise VkbdError(f"{path}: language model file not found")
        probs: list[dict[tuple[str, ...], tuple[float, float]]] = []
        k = 0
        with open(path, encoding="utf-8") as fh:
            for lineno, line in enumerate(fh, 1):
                line = line.strip()
                if not line or line.startswith("ngram ") or line == "\\data\\":
                    continue
                if line.startswith("\\") and line.endswith("-grams:"):
                    k = int(line[1:line.index("-")])
                    while len(probs) < k:
                        probs.append({})
                    continue
                if line == "\\end\\":
                    break
                if k == 0:
                    continue
                parts = line.split()
                try:
                    lp = float(parts[0]) * LN10
                    gram = tuple(parts[1:1 + k])
                    bow = float(parts[1 + k]) * LN10 if len(parts) > 1 + k else 0.0
                except (ValueError, IndexError):
                    raise VkbdError(f"{path}: line {lineno}: not an ARPA {k}-gram entry: {line[:60]!r}") from None
                if len(gram) != k:
                    raise VkbdError(f"{path}: line {lineno}: expected {k} tokens in a {k}-gram entry")
                probs[k - 1][gram] = (lp, bow)
        if not probs or not probs[0]:
            raise VkbdError(f"{path}: no n-grams found; is this an ARPA file?")
        return cls(order=len(probs), probs=probs)


def estimate(counts: list[dict[tuple[str, ...], float]], smoothing: Smoothing = "kneser-ney",
             lower_unigram: dict[str, float] | None = None) -> NgramLM:
    """Interpolated smoothing of raw counts into an ARPA-representable model.

    Interpolated models fit ARPA exactly: a seen n-gram stores its interpolated probability, a context
    stores the interpolation weight γ(h) as its back-off, so an unseen word gets γ(h)·P(w | h').
    Kneser-Ney replaces lower-order counts by continuation counts (distinct left contexts), except
    for n-grams starting with <s>, which cannot be extended to the left.
    """
    order = len(counts)
    if not counts[0]:
        raise VkbdError("language model: the training text has no tokens")
    if smoothing not in ("kneser-ney", "witten-bell"):
        raise VkbdError(f"language model: unknown smoothing {smoothing!r} (kneser-ney or witten-bell)")
    adj: list[dict[tuple[str, ...], float]] = [dict(c) for c in counts]
    if smoothing == "kneser-ney":
        for k in range(order - 1):  # order k+1 gets continuation counts from order k+2
            cont: dict[tuple[str, ...], float] = defaultdict(float)
            for gram in counts[k + 1]:
                cont[gram[1:]] += 1.0
            adj[k] = {g: (c if g[0] == BOS else cont.get(g, c)) for g, c in counts[k].items()}
    if lower_unigram is not None:
        adj[0] = {(w,): c for w, c in lower_unigram.items()}
        adj[0][(EOS,)] = counts[0].get((EOS,), max(lower_unigram.values()))
    discounts = [_discount(a) for a in adj]

    # context totals and number of distinct followers, per order
    totals: list[dict[tuple[str, ...], float]] = []
    types: list[dict[tuple[str, ...], int]] = []
    for k in range(order):
        tot: dict[tuple[str, ...], float] = defaultdict(float)
        typ: dict[tuple[str, ...], int] = defaultdict(int)
        for g, c in adj[k].items():
            tot[g[:-1]] += c
            typ[g[:-1]] += 1
        totals.append(dict(tot))
        types.append(dict(typ))

    def gamma(k: int, h: tuple[str, ...]) -> float:
        c_h, t_h = totals[k][h], types[k][h]
        if smoothing == "kneser-ney":
            return discounts[k] * t_h / c_h
        return t_h / (c_h + t_h)

    vocab_size = len(adj[0]) + 1  # + <unk>
    probs: list[dict[tuple[str, ...], tuple[float, float]]] = [dict() for _ in range(order)]
    p_lower: dict[tuple[str, ...], float] = {}
    for k in range(order):
        p_here: dict[tuple[str, ...], float] = {}
        for g, c in adj[k].items():
            h = g[:-1]
            c_h, t_h = totals[k][h], types[k][h]
            lower = 1.0 / vocab_size if k == 0 else p_lower[g[1:]]
            if smoothing == "kneser-ney":
                p = max(c - discounts[k], 0.0) / c_h + gamma(k, h) * lower
            else:
                p = (c + t_h * lower) / (c_h + t_h)
            p_here[g] = p
        p_lower = p_here
        probs[k] = {g: (math.log(p), 0.0) for g, p in p_here.items()}
    probs[0][(UNK,)] = (math.log(gamma(0, ()) / vocab_size), 0.0)
    probs[0][(BOS,)] = (-99.0 * LN10, 0.0)
    for k in range(1, order):  # back-off weights live on the context n-grams
        for h in totals[k]:
            table = probs[k - 1]
            lp = table[h][0] if h in table else None
            if lp is None:
                continue  # context never seen as an n-gram of its own (cannot happen for our counts)
            table[h] = (lp, math.log(gamma(k, h)))
    return NgramLM(order=order, probs=probs)
