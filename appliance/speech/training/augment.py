"""Training-time acoustic variation: background noises, room reverberation, level, and the
pause before and after speech that the endpointer leaves around an utterance.

These noises are made here for training and differ from the evaluation set's generators
(``appliance.speech.evaluation.evalset.make_noise``): coloured noises with a random spectral tilt,
machine noise with random tones and modulation, and babble from training voices only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ, to_pcm16

NOISE_KINDS = ("coloured", "machine", "babble")


@dataclass(frozen=True)
class Augmentation:
    noise: str  # "" for none, else one of NOISE_KINDS
    snr_db: float
    rt60_s: float  # 0: no reverberation
    peak_dbfs: float
    lead_s: float
    tail_s: float

    def as_dict(self) -> dict[str, float | str]:
        return {"noise": self.noise, "snr_db": round(self.snr_db, 1),
                "rt60_s": round(self.rt60_s, 2), "peak_dbfs": round(self.peak_dbfs, 1),
                "lead_s": round(self.lead_s, 2), "tail_s": round(self.tail_s, 2)}


def draw(rng: np.random.Generator, noisy: bool) -> Augmentation:
    return Augmentation(
        noise=str(rng.choice(NOISE_KINDS)) if noisy else "",
        snr_db=float(rng.uniform(-3.0, 20.0)) if noisy else 0.0,
        rt60_s=float(rng.uniform(0.15, 0.7)) if rng.random() < 0.35 else 0.0,
        peak_dbfs=float(rng.uniform(-16.0, -2.0)),
        lead_s=float(rng.uniform(0.1, 0.45)),
        tail_s=float(rng.uniform(0.05, 0.6)),
    )


def coloured_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """White (0) to brown (-2) spectra: 1/f^alpha with a random alpha."""
    alpha = rng.uniform(0.0, 2.0)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / SAMPLE_RATE_HZ)
    f[0] = f[1]
    spec *= (f / 100.0) ** (-alpha / 2.0)
    return np.fft.irfft(spec, n)


def machine_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """Low-passed broadband noise with a motor's tones and a slow wobble (fans, pumps,
    motors: the exoskeleton's own actuators included)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / SAMPLE_RATE_HZ)
    spec *= 1.0 / (1.0 + (f / rng.uniform(150.0, 2500.0)) ** rng.uniform(1.0, 3.0))
    x = np.fft.irfft(spec, n)
    t = np.arange(n) / SAMPLE_RATE_HZ
    base_hz = rng.uniform(40.0, 400.0)
    for k in range(1, int(rng.integers(1, 6)) + 1):
        x += rng.uniform(0.05, 0.5) * x.std() / k * np.sin(2 * np.pi * k * base_hz * t
                                                           + rng.uniform(0, 6.3))
    x *= 1.0 + rng.uniform(0.0, 0.3) * np.sin(2 * np.pi * rng.uniform(0.2, 3.0) * t)
    return x


def room_impulse_response(rt60_s: float, rng: np.random.Generator) -> np.ndarray:
    """Exponentially decaying noise after a direct path: a plain statistical room model."""
    n = int(rt60_s * SAMPLE_RATE_HZ)
    t = np.arange(n) / SAMPLE_RATE_HZ
    tail = rng.standard_normal(n) * np.exp(-6.9 * t / rt60_s)
    tail[: int(0.002 * SAMPLE_RATE_HZ)] = 0.0
    h = tail * rng.uniform(0.1, 0.4) / (np.sqrt(np.sum(tail**2)) + 1e-12)
    h[0] = 1.0
    return h


def active_power(x: np.ndarray) -> float:
    """Mean power of 10 ms frames within 30 dB of the loudest (speech without pauses)."""
    n = len(x) // 160 * 160
    if n == 0:
        return float(np.mean(x**2) + 1e-9)
    p = np.mean(x[:n].reshape(-1, 160).astype(np.float64) ** 2, axis=1) + 1e-9
    return float(np.mean(p[p > p.max() * 1e-3]))


def apply(speech: np.ndarray, aug: Augmentation, rng: np.random.Generator,
          babble: np.ndarray | None) -> np.ndarray:
    """int16 speech -> augmented int16 clip (lead pause + speech + tail pause)."""
    x = speech.astype(np.float64)
    if aug.rt60_s > 0:
        x = np.convolve(x, room_impulse_response(aug.rt60_s, rng))[: len(x) + int(
            0.3 * aug.rt60_s * SAMPLE_RATE_HZ)]
    power = active_power(x)
    lead, tail = int(aug.lead_s * SAMPLE_RATE_HZ), int(aug.tail_s * SAMPLE_RATE_HZ)
    x = np.concatenate((np.zeros(lead), x, np.zeros(tail)))
    if aug.noise:
        n = len(x)
        if aug.noise == "coloured":
            noise = coloured_noise(n, rng)
        elif aug.noise == "machine":
            noise = machine_noise(n, rng)
        else:
            if babble is None or len(babble) < 2:
                raise ValueError("babble noise needs a babble bank")
            start = int(rng.integers(0, len(babble)))
            noise = np.tile(babble, n // len(babble) + 2)[start : start + n]
        noise = noise / (np.sqrt(np.mean(noise**2)) + 1e-12)
        x = x + noise * np.sqrt(power / 10.0 ** (aug.snr_db / 10.0))
    peak = np.abs(x).max()
    if peak > 0:
        x *= 32767.0 * 10.0 ** (aug.peak_dbfs / 20.0) / peak
    return to_pcm16(x)
