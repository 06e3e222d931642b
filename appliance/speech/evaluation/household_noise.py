"""Household noises that no choice of the speech engines was made on, for a benchmark.

Why: the eval set has three noises (a fan, six-talker babble, mains hum) and every threshold
of the engines was chosen on the first two, so its figures say little about a room with a
radio on or a kitchen. These four are made here from seeded random numbers, like the eval
set's own (``evalset.make_noise``), because no noise recording can be had on these machines;
``benchmarks/speech_other_noises.py`` mixes them into the eval set's clean files. They are
models, not recordings: read what is measured over them as a sign of how the engine holds up
in noise it never met, not as a given room.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ


def _shaped(rng: np.random.Generator, n: int, gain: Callable[[np.ndarray], np.ndarray]
            ) -> np.ndarray:
    """White noise given the magnitude response ``gain(f_hz)``."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / SAMPLE_RATE_HZ)
    return np.fft.irfft(spec * gain(f), n)


def pink(n: int, rng: np.random.Generator) -> np.ndarray:
    """Equal power in every octave (rain, a shower, an air conditioner): flatter than the
    eval set's fan, which falls faster above 400 Hz and carries blade tones."""
    return _shaped(rng, n, lambda f: 1.0 / np.sqrt(np.maximum(f, 20.0)))


def _tone(freq_hz: float, n: int, decay_s: float, attack_s: float = 0.01,
          harmonics: int = 5) -> np.ndarray:
    """A harmonic tone (partials falling as 1/k) with a linear attack and exponential decay."""
    t = np.arange(n) / SAMPLE_RATE_HZ
    x = sum(np.sin(2 * np.pi * k * freq_hz * t) / k for k in range(1, harmonics + 1)
            if k * freq_hz < SAMPLE_RATE_HZ / 2)
    env = np.minimum(t / attack_s, 1.0) * np.exp(-t / decay_s)
    return np.asarray(x) * env


def music(n: int, rng: np.random.Generator) -> np.ndarray:
    """Four chords of two seconds (I V vi IV) over and over, a bass note on every beat, an
    eighth-note melody from the major scale, a kick on beats one and three, a hi-hat on
    every eighth; 120 beats a minute, the key and the start at random."""
    beat = SAMPLE_RATE_HZ // 2
    total = n + 8 * beat
    x = np.zeros(total)
    root_hz = 110.0 * 2 ** (rng.integers(0, 12) / 12)
    scale = (0, 2, 4, 5, 7, 9, 11, 12)
    chords = ((0, 4, 7), (7, 11, 14), (9, 12, 16), (5, 9, 12))

    def hz(semitones: float, octave: int = 0) -> float:
        return float(root_hz * 2 ** (octave + semitones / 12))

    for b in range(total // beat):
        at = b * beat
        chord = chords[(b // 4) % 4]
        if b % 4 == 0:
            for s in chord:
                seg = _tone(hz(s, 1), min(4 * beat, total - at), decay_s=1.5, attack_s=0.05)
                x[at : at + len(seg)] += 0.25 * seg
        seg = _tone(hz(chord[0], -1), min(beat, total - at), decay_s=0.25)
        x[at : at + len(seg)] += 0.6 * seg
        if b % 2 == 0:
            kick = _tone(55.0, min(beat // 2, total - at), decay_s=0.08, attack_s=0.002,
                         harmonics=1)
            x[at : at + len(kick)] += 0.8 * kick
        for e in (0, beat // 2):
            start = at + e
            note = hz(scale[int(rng.integers(0, len(scale)))], 2)
            seg = _tone(note, min(beat // 2, total - start), decay_s=0.2)
            x[start : start + len(seg)] += 0.35 * seg
            hat = rng.standard_normal(min(SAMPLE_RATE_HZ // 50, total - start))
            decay = np.exp(-np.arange(len(hat)) / (SAMPLE_RATE_HZ * 0.005))
            hat = np.diff(hat, prepend=0.0) * decay
            x[start : start + len(hat)] += 0.15 * hat
    start = int(rng.integers(0, 8 * beat))
    return x[start : start + n]


def clatter(n: int, rng: np.random.Generator) -> np.ndarray:
    """Clicks and ringing metal: damped partials between 1.5 and 6 kHz behind a 5 ms burst."""
    x = np.zeros(n)
    at = int(rng.exponential(SAMPLE_RATE_HZ / 2.5))
    while at < n:
        m = min(int(0.3 * SAMPLE_RATE_HZ), n - at)
        t = np.arange(m) / SAMPLE_RATE_HZ
        ring = sum(np.sin(2 * np.pi * rng.uniform(1500, 6000) * t + rng.uniform(0, 6))
                   * np.exp(-t / rng.uniform(0.03, 0.15)) for _ in range(3))
        click = np.zeros(m)
        k = min(SAMPLE_RATE_HZ // 200, m)
        click[:k] = rng.standard_normal(k)
        x[at : at + m] += 10 ** (rng.uniform(-12, 0) / 20) * (np.asarray(ring) + 2 * click)
        at += int(rng.exponential(SAMPLE_RATE_HZ / 2.5)) + k
    return x


def street(n: int, rng: np.random.Generator) -> np.ndarray:
    """A steady low rumble, and cars passing: noise under 1 kHz swelling over 1.5-3 s."""
    rumble = _shaped(rng, n, lambda f: 1.0 / (1.0 + (f / 150.0) ** 2))
    rumble /= rumble.std() + 1e-12
    car = _shaped(rng, n, lambda f: 1.0 / (1.0 + (f / 800.0) ** 3))
    car /= car.std() + 1e-12
    t = np.arange(n) / SAMPLE_RATE_HZ
    duration_s = n / SAMPLE_RATE_HZ
    swell = np.zeros(n)
    for centre in rng.uniform(-1.5, duration_s + 1.5, size=max(1, int(duration_s / 2.5))):
        swell += np.exp(-0.5 * ((t - centre) / rng.uniform(0.4, 0.8)) ** 2)
    return 0.5 * rumble + car * swell * 1.5


NOISES: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "pink": pink, "music": music, "clatter": clatter, "street": street,
}


def normalized(x: np.ndarray) -> np.ndarray:
    """Unit power, as the eval set's noises are (``evalset.make_noise``)."""
    return x / (np.sqrt(np.mean(x**2)) + 1e-12)
