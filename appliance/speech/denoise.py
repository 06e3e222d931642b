"""RNNoise denoising and speech probability, streamed 10 ms at a time.

RNNoise works on 480-sample frames at 48 kHz. The pipeline runs at 16 kHz, so each 160-sample
frame is resampled up with a *streaming* soxr resampler (state kept between calls, no clicks at
frame edges), denoised, and resampled back. pyrnnoise's high-level class would re-open a PyAV
resampler on every call; its low-level ctypes binding of the bundled librnnoise is used
instead (see ``load_rnnoise_library``).

The output lags the input by the resamplers' group delay (a few ms); the caller sees that as
frames arriving slightly later, which the latency measurement includes.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import platform
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.speech.capture import FRAME_SAMPLES, SAMPLE_RATE_HZ, to_pcm16

RNNOISE_RATE_HZ = 48000
RNNOISE_FRAME = 480


@dataclass(frozen=True)
class DenoisedFrame:
    """One 10 ms frame at 16 kHz after denoising, the input frame it pairs with, and
    RNNoise's voice probability (0..1).

    Both streams come out together so that the pipeline can choose per utterance which one
    the recogniser hears and measure levels on the microphone signal, with one RNNoise run.
    """

    samples: np.ndarray  # int16, FRAME_SAMPLES: denoised
    speech_prob: float
    raw: np.ndarray  # int16, FRAME_SAMPLES: the microphone frame, in step with ``samples``


def load_rnnoise_library() -> ctypes.CDLL:
    """pyrnnoise's bundled librnnoise, bound as ``pyrnnoise.rnnoise`` binds it.

    Importing ``pyrnnoise.rnnoise`` runs the package's ``__init__``, which imports the
    high-level class and PyAV: 33 MB of RSS (measured) for nothing the pipeline uses. The
    same library file is opened directly instead, with the same signatures.
    """
    global _LIB
    if _LIB is None:
        spec = importlib.util.find_spec("pyrnnoise")  # locates without importing
        if spec is None or not spec.submodule_search_locations:
            raise RuntimeError("pyrnnoise is not installed")
        folder = Path(next(iter(spec.submodule_search_locations)))
        names = {"Linux": "librnnoise.so", "Darwin": "librnnoise.dylib",
                 "Windows": "rnnoise.dll"}
        lib = ctypes.CDLL(str(folder / names.get(platform.system(), "librnnoise.so")))
        lib.rnnoise_create.argtypes = [ctypes.c_void_p]
        lib.rnnoise_create.restype = ctypes.c_void_p
        lib.rnnoise_destroy.argtypes = [ctypes.c_void_p]
        lib.rnnoise_process_frame.argtypes = [
            ctypes.c_void_p, ctypes.POINTER(ctypes.c_float), ctypes.POINTER(ctypes.c_float)]
        lib.rnnoise_process_frame.restype = ctypes.c_float
        lib.rnnoise_get_frame_size.restype = ctypes.c_int
        _LIB = lib
    return _LIB


_LIB: ctypes.CDLL | None = None


class RnnoiseDenoiser:
    """Streaming RNNoise on 16 kHz frames. ``process`` returns 0..n frames (resampler delay)."""

    def __init__(self, quality: str = "LQ") -> None:
        import soxr

        self._lib = load_rnnoise_library()
        frame_size = self._lib.rnnoise_get_frame_size()
        if frame_size != RNNOISE_FRAME:
            raise RuntimeError(f"unexpected RNNoise frame size {frame_size}")
        self._soxr = soxr
        self._quality = quality
        self._state: int | None = None
        self._buf48 = np.empty(RNNOISE_FRAME, dtype=np.float32)
        self._ptr = self._buf48.ctypes.data_as(ctypes.POINTER(ctypes.c_float))
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        """Fresh RNNoise state and resamplers (forgets the learned noise and all history)."""
        self._free()
        self._state = self._lib.rnnoise_create(None)
        self._up = self._soxr.ResampleStream(SAMPLE_RATE_HZ, RNNOISE_RATE_HZ, 1, dtype="float32",
                                             quality=self._quality)
        self._down = self._soxr.ResampleStream(RNNOISE_RATE_HZ, SAMPLE_RATE_HZ, 1,
                                               dtype="float32", quality=self._quality)
        self._pending48 = np.zeros(0, dtype=np.float32)
        self._pending16 = np.zeros(0, dtype=np.float32)
        self._last_prob = 0.0
        # Input frames not yet paired with an output frame (the resamplers' delay).
        self._raw: deque[np.ndarray] = deque()

    def reset_network(self) -> None:
        """Fresh RNNoise state only: resampler continuity (and so the audio) is kept."""
        if self._state is not None:
            self._lib.rnnoise_destroy(self._state)
        self._state = self._lib.rnnoise_create(None)
        self.resets += 1

    def _free(self) -> None:
        if self._state is not None:
            self._lib.rnnoise_destroy(self._state)
            self._state = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: the library may be gone
            self._free()

    def process(self, frame: np.ndarray) -> list[DenoisedFrame]:
        self._raw.append(np.asarray(frame, dtype=np.int16))
        up = self._up.resample_chunk(frame.astype(np.float32))
        self._pending48 = np.concatenate((self._pending48, up))
        out48: list[np.ndarray] = []
        probs: list[float] = []
        while len(self._pending48) >= RNNOISE_FRAME:
            self._buf48[:] = self._pending48[:RNNOISE_FRAME]
            self._pending48 = self._pending48[RNNOISE_FRAME:]
            # RNNoise takes float samples on the int16 scale and works in place.
            probs.append(float(self._lib.rnnoise_process_frame(self._state, self._ptr, self._ptr)))
            out48.append(self._buf48.copy())
        if probs:
            self._last_prob = probs[-1]
            down = self._down.resample_chunk(np.concatenate(out48))
            self._pending16 = np.concatenate((self._pending16, down))
        result: list[DenoisedFrame] = []
        while len(self._pending16) >= FRAME_SAMPLES:
            samples = to_pcm16(self._pending16[:FRAME_SAMPLES])
            self._pending16 = self._pending16[FRAME_SAMPLES:]
            # One 16 kHz frame spans one RNNoise frame; the newest probability is the closest.
            prob = probs[min(len(result), len(probs) - 1)] if probs else self._last_prob
            raw = self._raw.popleft() if self._raw else samples
            result.append(DenoisedFrame(samples, prob, raw))
        return result
