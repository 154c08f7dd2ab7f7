"""The one interval method: percentile bootstrap over phrases, inside the quantity's range."""

import math

import numpy as np
import pytest

from vkbd.intervals import MIN_RELIABLE, mean_interval, paired_difference, unreliable_note


def skewed_phrase_values(n: int, seed: int) -> dict[str, np.ndarray]:
    """Per-phrase WPM, CER % and IKI ms shaped like simulated ones: long right tails, many zero CERs,
    a few stalled phrases with a huge IKI."""
    rng = np.random.default_rng(seed)
    iki = rng.lognormal(np.log(300), 0.4, n)
    iki[rng.random(n) < 0.2] = 2400.0 + rng.random() * 100  # stalled: the time limit
    cer = np.where(rng.random(n) < 0.6, 0.0, rng.uniform(0, 100, n))
    return {"wpm": 60_000 / 5 / iki, "cer": cer, "iki": iki}


@pytest.mark.parametrize("n", [2, 5, 500])
def test_interval_never_leaves_the_phrases_range(n):
    for seed in range(20):
        for name, v in skewed_phrase_values(n, seed).items():
            iv = mean_interval(v)
            assert v.min() <= iv.low <= iv.mean <= iv.high <= v.max(), (name, n, seed, iv)
            assert iv.low >= 0.0 and (name != "cer" or iv.high <= 100.0)


def test_interval_matches_the_normal_one_for_many_phrases_and_is_seeded():
    x = np.random.default_rng(0).normal(10.0, 1.0, 400)
    iv = mean_interval(x, n_resamples=500, seed=1)
    assert iv.low < x.mean() < iv.high and iv.high - iv.low == pytest.approx(2 * 1.96 / 20, rel=0.25)
    assert mean_interval(x, n_resamples=500, seed=1) == iv
    assert mean_interval(x[::-1], n_resamples=500, seed=1) == iv  # order of the phrases does not matter


def test_degenerate_inputs():
    assert mean_interval([3.0]) == mean_interval([3.0, math.nan]) and mean_interval([3.0]).low == 3.0
    empty = mean_interval([math.nan])
    assert empty.n == 0 and math.isnan(empty.mean) and empty.text(1) == "n/a"
    assert mean_interval([2.0, 2.0, 2.0]).text(1) == "2.0 [2.0, 2.0]"


def test_paired_difference_cancels_what_a_phrase_does_to_both():
    rng = np.random.default_rng(3)
    phrase_effect = rng.normal(0, 50, 40)  # hard phrases are hard on both keyboards
    a = 300 + phrase_effect + rng.normal(0, 1, 40)
    b = a + 5 + rng.normal(0, 1, 40)
    d = paired_difference(a, b)
    assert 0 < d.low < 5 < d.high < 10  # clearly positive although a's and b's own intervals overlap
    assert mean_interval(a).high > mean_interval(b).low
    c = np.array(b)
    c[0] = math.nan
    assert paired_difference(a, c).n == 39
    with pytest.raises(ValueError):
        paired_difference(a, b[:3])


def test_unreliable_note_below_ten_phrases():
    assert "5 phrases are unreliable" in unreliable_note(5)
    assert unreliable_note(MIN_RELIABLE) is None
