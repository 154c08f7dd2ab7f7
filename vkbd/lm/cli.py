"""`vkbd lm build`: train the decoder's language models on a corpus."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from vkbd.errors import VkbdError

lm_app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)


@lm_app.callback()
def _group() -> None:
    """Build language models."""  # a callback keeps this a command group even with a single command


@lm_app.command("build")
def lm_build_command(
    corpus: List[Path] = typer.Argument(..., help="plain-text corpus file(s)"),
    output: Path = typer.Option(..., "-o", "--output", help="directory to write char.arpa, word.arpa, meta.json"),
    word_order: int = typer.Option(4, "--word-order", help="word n-gram order"),
    char_order: int = typer.Option(5, "--char-order", help="character n-gram order"),
    smoothing: str = typer.Option("kneser-ney", "--smoothing", help="kneser-ney or witten-bell (word model)"),
) -> None:
    """Train the character and word language models on plain text."""
    from vkbd.files import check_output
    from vkbd.lm.build import build_from_corpus

    check_output(output, "-o", corpus, directory=True)
    if smoothing not in ("kneser-ney", "witten-bell"):
        raise VkbdError(f"--smoothing must be kneser-ney or witten-bell, got {smoothing!r}")
    meta = build_from_corpus(corpus, output, word_order=word_order, char_order=char_order, smoothing=smoothing)
    typer.echo(f"{output}: {meta.n_words} words, vocabulary {meta.vocab_size}, "
               f"word {meta.word_order}-gram ({meta.word_smoothing}), char {meta.char_order}-gram, "
               f"{meta.build_seconds:.1f} s")


@lm_app.command("perplexity")
def lm_perplexity_command(
    text: Path = typer.Argument(..., help="plain text, one sentence per line (e.g. a phrase set)"),
    lm: Optional[Path] = typer.Option(None, "--lm", help="language-model dir (default: a built-in one)"),
    builtin: str = typer.Option("wordfreq", "--builtin", help="built-in model without --lm: wordfreq (the "
                                "default) or symspell (the earlier default)"),
) -> None:
    """Word-model perplexity on a text, with its out-of-vocabulary rate."""
    from vkbd.lm import text as textmod
    from vkbd.lm.build import default_lm_dir, load_lms

    lms = load_lms(lm if lm is not None else default_lm_dir(builtin))
    lines = textmod.read_corpus(text).splitlines()
    ppl, n, oov = lms.word.perplexity(textmod.words(line) for line in lines if textmod.words(line))
    typer.echo(f"{text}: word perplexity {ppl:.1f} over {n} tokens (with </s>), OOV {100 * oov / n:.2f} % "
               f"({lm if lm is not None else 'built-in ' + builtin})")
