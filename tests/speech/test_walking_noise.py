"""The model of the exoskeleton's own sound (benchmarks/speech_while_walking.py)."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.speech.evaluation.walking_noise import (
    SAMPLE_RATE_HZ,
    Gait,
    MotorSound,
    steady_gait,
    walking_noise,
)


def constant_gait(speed_deg_s: float, ticks: int = 400) -> Gait:
    """Every joint turning at one speed, the knees never bending back (no heel strikes)."""
    return Gait(np.full((ticks, 6), speed_deg_s), np.zeros((ticks, 6)))


def spectrum_peaks_hz(x: np.ndarray, count: int) -> list[float]:
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    f = np.fft.rfftfreq(len(x), 1.0 / SAMPLE_RATE_HZ)
    return sorted(float(f[i]) for i in np.argsort(spec)[-count:])


def test_pitch_follows_the_joint_speed() -> None:
    """36 deg/s through 100:1 is 10 shaft revolutions/s: 40 Hz electrical with 4 pole
    pairs, the mesh tone at 60 teeth x 10 = 600 Hz; twice as fast, twice the pitch."""
    sound = MotorSound()
    slow = walking_noise(SAMPLE_RATE_HZ, constant_gait(36.0), np.random.default_rng(1), sound)
    fast = walking_noise(SAMPLE_RATE_HZ, constant_gait(72.0), np.random.default_rng(1), sound)
    assert min(abs(f - 40.0) for f in spectrum_peaks_hz(slow, 5)) <= 2.0
    assert min(abs(f - 80.0) for f in spectrum_peaks_hz(fast, 5)) <= 2.0
    for x, mesh_hz in ((slow, 600.0), (fast, 1200.0)):
        spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
        f = np.fft.rfftfreq(len(x), 1.0 / SAMPLE_RATE_HZ)
        band = spec[(f > mesh_hz - 20) & (f < mesh_hz + 20)].max()
        beside = spec[(f > mesh_hz + 100) & (f < mesh_hz + 200)].max()
        assert band > 10 * beside


def test_still_joints_make_no_sound() -> None:
    """Standing still, nothing turns and nothing strikes the floor: silence, not noise
    scaled up to unit RMS."""
    x = walking_noise(SAMPLE_RATE_HZ, constant_gait(0.0), np.random.default_rng(2))
    assert np.all(np.isfinite(x))
    assert np.max(np.abs(x)) < 1e-6


def test_nothing_above_the_tone_limit() -> None:
    """Tones that would pass Nyquist are left out, so nothing aliases into the speech band."""
    x = walking_noise(SAMPLE_RATE_HZ, constant_gait(300.0), np.random.default_rng(3))
    spec = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1.0 / SAMPLE_RATE_HZ)
    assert spec[f > 7600].sum() < 0.01 * spec.sum()


@pytest.fixture(scope="module")
def gait() -> Gait:
    return steady_gait(8.0)


def test_the_gait_sound_rises_and_falls_with_the_steps(gait: Gait) -> None:
    """The shipped gait's motors: unit RMS, the same for the same seed, and far from steady:
    the level of 250 ms stretches moves with the gait cycle."""
    assert gait.speeds_deg_s.shape == gait.angles_deg.shape == (800, 6)
    assert gait.speeds_deg_s.max() > 30.0
    n = 4 * SAMPLE_RATE_HZ
    x = walking_noise(n, gait, np.random.default_rng(4))
    assert np.sqrt(np.mean(x**2)) == pytest.approx(1.0, rel=1e-6)
    assert np.array_equal(x, walking_noise(n, gait, np.random.default_rng(4)))
    assert not np.array_equal(x, walking_noise(n, gait, np.random.default_rng(5)))
    levels_db = 10 * np.log10(np.mean(x.reshape(16, -1) ** 2, axis=1))
    assert levels_db.max() - levels_db.min() > 3.0


def test_the_heel_strikes_are_heard(gait: Gait) -> None:
    """Louder heel strikes raise the short peaks of the sound over its RMS."""
    n = 4 * SAMPLE_RATE_HZ
    quiet = walking_noise(n, gait, np.random.default_rng(6), MotorSound(heel_strike_level=0.0))
    loud = walking_noise(n, gait, np.random.default_rng(6), MotorSound(heel_strike_level=6.0))
    assert np.abs(loud).max() > 1.5 * np.abs(quiet).max()
