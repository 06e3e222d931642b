"""The noises of benchmarks/speech_other_noises.py are what their names say."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.speech.capture import SAMPLE_RATE_HZ
from appliance.speech.evaluation.household_noise import NOISES, normalized

N = 4 * SAMPLE_RATE_HZ


def band_share(x: np.ndarray, lo_hz: float, hi_hz: float) -> float:
    power = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1.0 / SAMPLE_RATE_HZ)
    return float(power[(f >= lo_hz) & (f < hi_hz)].sum() / power.sum())


def flatness(x: np.ndarray) -> float:
    """Geometric over arithmetic mean of the power spectrum: 1 for white noise, near 0 for
    a few tones."""
    power = np.abs(np.fft.rfft(x))[1:] ** 2 + 1e-20
    return float(np.exp(np.mean(np.log(power))) / np.mean(power))


@pytest.mark.parametrize("kind", sorted(NOISES))
def test_a_noise_is_the_same_for_the_same_seed_and_another_for_another(kind: str) -> None:
    make = NOISES[kind]
    a = make(N, np.random.default_rng(3))
    assert a.shape == (N,) and np.isfinite(a).all() and a.std() > 0
    np.testing.assert_array_equal(a, make(N, np.random.default_rng(3)))
    assert not np.allclose(a, make(N, np.random.default_rng(4)))
    assert np.mean(normalized(a) ** 2) == pytest.approx(1.0)


def test_pink_has_about_equal_power_per_octave() -> None:
    x = NOISES["pink"](N, np.random.default_rng(1))
    low, high = band_share(x, 250, 500), band_share(x, 2000, 4000)
    assert 0.6 < high / low < 1.6  # white noise: 8


def test_street_is_low_and_clatter_is_high_and_sparse() -> None:
    street = NOISES["street"](N, np.random.default_rng(1))
    assert band_share(street, 0, 1000) > 0.9
    clatter = NOISES["clatter"](N, np.random.default_rng(1))
    assert band_share(clatter, 1000, 8000) > 0.8
    frames = np.mean(clatter.reshape(-1, 160) ** 2, axis=1)
    assert np.median(frames) < 0.01 * frames.max()  # mostly quiet between the events


def test_music_is_tonal_where_pink_is_not() -> None:
    music = NOISES["music"](N, np.random.default_rng(1))
    pink = NOISES["pink"](N, np.random.default_rng(1))
    assert flatness(music) < 0.1 * flatness(pink)
