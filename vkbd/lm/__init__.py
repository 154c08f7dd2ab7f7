"""Language models for the decoder: character 5-gram and word n-gram, interpolated KN / Witten-Bell, ARPA."""

from vkbd.lm.build import LMBundle, LMMeta, build_default, build_from_corpus, default_lm_dir, load_lms
from vkbd.lm.ngram import NgramLM, count_ngrams, estimate

__all__ = ["LMBundle", "LMMeta", "NgramLM", "build_default", "build_from_corpus", "count_ngrams",
           "default_lm_dir", "estimate", "load_lms"]
