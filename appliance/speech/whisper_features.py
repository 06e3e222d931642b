"""Whisper's log-mel input features, in numpy.

Whisper was trained on one fixed front end (16 kHz, 25 ms Hann window, 10 ms hop, 80
Slaney-scale mel bands, log10, the top 80 dB kept, scaled to about -1..1); the encoder only
works on exactly those features. Written here (about 40 lines) instead of taken from
faster-whisper because that package also pulls PyAV and huggingface_hub for file decoding and
downloads, which the appliance never does.
"""

from __future__ import annotations

import functools

import numpy as np

SAMPLE_RATE_HZ = 16000
N_FFT = 400
HOP = 160
N_MELS = 80


@functools.cache
def mel_filters(n_mels: int = N_MELS) -> np.ndarray:
    """Slaney-style mel filter bank (librosa's default, which Whisper used): (n_mels, 201)."""
    fft_hz = np.fft.rfftfreq(N_FFT, 1.0 / SAMPLE_RATE_HZ)
    mels = np.linspace(0.0, 45.245640471924965, n_mels + 2)  # 0 Hz .. 8 kHz in Slaney mel
    f_sp = 200.0 / 3
    hz = f_sp * mels
    log_from = 1000.0 / f_sp  # linear below 1 kHz, logarithmic above
    log_step = np.log(6.4) / 27.0
    high = mels >= log_from
    hz[high] = 1000.0 * np.exp(log_step * (mels[high] - log_from))
    ramps = hz[:, None] - fft_hz[None, :]
    lower = -ramps[:-2] / np.diff(hz)[:-1, None]
    upper = ramps[2:] / np.diff(hz)[1:, None]
    weights = np.maximum(0.0, np.minimum(lower, upper))
    weights *= (2.0 / (hz[2:] - hz[:-2]))[:, None]  # equal energy per band
    return weights.astype(np.float32)


def log_mel(audio: np.ndarray) -> np.ndarray:
    """(80, frames) features of float audio at 16 kHz, frames = len // 160 (even).

    Centred frames with reflection at the edges, like torch.stft(center=True); the last
    frame is dropped as Whisper does. The frame count is made even because the encoder's
    second convolution has stride 2.
    """
    x = np.asarray(audio, dtype=np.float32)
    if x.ndim != 1 or x.size < N_FFT:
        raise ValueError("need at least 25 ms of mono audio")
    padded = np.pad(x, (N_FFT // 2, N_FFT // 2), mode="reflect")
    n_frames = 1 + (padded.size - N_FFT) // HOP
    idx = np.arange(N_FFT)[None, :] + HOP * np.arange(n_frames)[:, None]
    window = np.hanning(N_FFT + 1)[:-1].astype(np.float32)
    spectrum = np.fft.rfft(padded[idx] * window, axis=1)
    power = (np.abs(spectrum[:-1]) ** 2).T.astype(np.float32)  # (201, frames - 1)
    mel = mel_filters() @ power
    logs = np.log10(np.maximum(mel, 1e-10))
    logs = np.maximum(logs, logs.max() - 8.0)
    feats = (logs + 4.0) / 4.0
    even = feats.shape[1] - feats.shape[1] % 2
    return np.ascontiguousarray(feats[:, :even], dtype=np.float32)
