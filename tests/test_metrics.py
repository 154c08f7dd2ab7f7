import math

import pytest

from vkbd.metrics import cer, levenshtein, mean_iki_ms, wpm


def test_levenshtein_hand_computed():
    assert levenshtein("kitten", "sitting") == 3
    assert levenshtein("", "abc") == 3 and levenshtein("abc", "") == 3
    assert levenshtein("the cat", "the cat") == 0
    assert levenshtein("the cat", "thecat") == 1  # a missing space counts


def test_cer_counts_spaces_in_the_stimulus_length():
    assert cer("the cat", "the cat") == 0.0
    assert cer("the cat", "thx cat") == pytest.approx(1 / 7)
    assert cer("ab", "") == 1.0
    with pytest.raises(ValueError):
        cer("", "x")


def test_cer_ignores_case():
    """The keyboards have no shift key: case is neither right nor wrong."""
    assert cer("Hello World", "hello world") == 0.0
    assert cer("The Cat", "thx cat") == pytest.approx(1 / 7)


def test_wpm_definition():
    # (|T| - 1) / S * 60 / 5: 11 characters in 2 s -> 10 / 2 * 12 = 60 WPM
    assert wpm("hello world", 2.0) == pytest.approx(60.0)
    assert math.isnan(wpm("a", 1.0)) and math.isnan(wpm("ab", 0.0))


def test_iki():
    assert mean_iki_ms([0, 300, 500, 1100]) == pytest.approx(1100 / 3)
    assert math.isnan(mean_iki_ms([5.0]))
