"""Audio sources with one streaming shape: an iterator of 10 ms frames of 16 kHz mono int16.

Every later stage (denoiser, endpointer, recogniser) is written against this single format, so
a file, a pipe and a headset are interchangeable and the tests use the same path as the device.
Files in other formats are converted here (soxr), never downstream.
"""

from __future__ import annotations

import struct
import sys
import wave
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO, Protocol

import numpy as np

SAMPLE_RATE_HZ = 16000
FRAME_SAMPLES = 160  # 10 ms: RNNoise's frame length, and a fine grid for endpointing
FRAME_DURATION_S = FRAME_SAMPLES / SAMPLE_RATE_HZ


class AudioReadError(RuntimeError):
    """A file or stream cannot be read as audio (one line for the user, no traceback)."""


class AudioSource(Protocol):
    """Anything that yields 16 kHz mono int16 frames of ``FRAME_SAMPLES`` samples."""

    def frames(self) -> Iterator[np.ndarray]: ...


def to_pcm16(x: np.ndarray) -> np.ndarray:
    """Float samples at int16 scale rounded (half to even) and clipped to int16: an
    overshoot past full scale (a resampler's, a gain's, a mix's) is clipped, never wrapped.
    Every path that makes int16 audio goes through this one rounding."""
    return np.clip(np.round(x), -32768, 32767).astype(np.int16)


def to_mono_16k(samples: np.ndarray, rate_hz: int) -> np.ndarray:
    """Mix channels down and resample to 16 kHz int16 (samples: (n,) or (n, channels))."""
    import soxr

    x = samples.astype(np.float32)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if rate_hz != SAMPLE_RATE_HZ:
        x = soxr.resample(x, rate_hz, SAMPLE_RATE_HZ, quality="HQ")
    return to_pcm16(x)


def from_16k(samples: np.ndarray, rate_hz: int, channels: int) -> np.ndarray:
    """16 kHz mono int16 resampled to ``rate_hz`` and copied to ``channels``: (n, channels)
    int16, for a headset that plays only at its own rate or only in stereo."""
    import soxr

    x = samples.astype(np.float32).reshape(-1)
    if rate_hz != SAMPLE_RATE_HZ:
        x = soxr.resample(x, SAMPLE_RATE_HZ, rate_hz, quality="HQ")
    return np.repeat(to_pcm16(x)[:, None], channels, axis=1)


class StreamResampler:
    """soxr HQ as a stream between a device's rate and the pipeline's, in blocks of any
    size on each side: the microphone pushes its device blocks and takes 10 ms frames, the
    headset output pushes 10 ms of prompt and takes what the device asks for."""

    def __init__(self, in_rate_hz: int, out_rate_hz: int) -> None:
        import soxr

        self._resampler = soxr.ResampleStream(in_rate_hz, out_rate_hz, 1, dtype="float32",
                                              quality="HQ")
        self._pending = np.zeros(0, np.float32)

    def __len__(self) -> int:
        """Samples resampled and not yet taken."""
        return len(self._pending)

    def push(self, samples: np.ndarray) -> None:
        chunk = self._resampler.resample_chunk(np.asarray(samples, np.float32).reshape(-1))
        self._pending = np.concatenate([self._pending, chunk])

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` samples as int16 (fewer when fewer are pending)."""
        out, self._pending = self._pending[:n], self._pending[n:]
        return to_pcm16(out)


#: WAV format tags that Python 3.11's ``wave`` refuses and libsndfile reads: IEEE float,
#: A-law and mu-law (telephone and dictation devices), WAVE_FORMAT_EXTENSIBLE. Other tags
#: (ADPCM, GSM, ...) stay refused: no device a therapist would use writes them.
_LIBSNDFILE_TAGS = frozenset({3, 6, 7, 0xFFFE})
#: The containers ``_read_with_libsndfile`` takes: WAV in its plain and extensible forms.
_WAV_CONTAINERS = frozenset({"WAV", "WAVEX"})


def read_wav(path: str | Path) -> np.ndarray:
    """Read a WAV file (PCM 8/16/24/32-bit, float, A-law or mu-law, plain or extensible, any
    rate, any channels) as 16 kHz mono int16."""
    p = Path(path)
    try:
        with wave.open(str(p), "rb") as w:
            channels = w.getnchannels()
            width = w.getsampwidth()
            rate = w.getframerate()
            raw = w.readframes(w.getnframes())
    except FileNotFoundError:
        raise AudioReadError(f"{p}: file not found") from None
    except IsADirectoryError:
        raise AudioReadError(f"{p}: is a directory") from None
    except wave.Error as exc:
        if str(exc) in {f"unknown format: {tag}" for tag in _LIBSNDFILE_TAGS}:
            return _read_with_libsndfile(p, str(exc))
        raise AudioReadError(f"{p}: not a readable PCM WAV file ({exc})") from None
    except (EOFError, OSError, RuntimeError, ValueError, struct.error) as exc:
        # RuntimeError: wave's chunk reader on a chunk size past the file's end; the others
        # for headers cut or out of range (found by mutating files, tests/speech/test_capture)
        raise AudioReadError(f"{p}: not a readable PCM WAV file "
                             f"({exc or type(exc).__name__})") from None
    if rate <= 0 or channels <= 0:
        raise AudioReadError(f"{p}: invalid header (rate {rate}, channels {channels})")
    raw = raw[: len(raw) // max(width, 1) * max(width, 1)]  # a file cut inside a sample
    if width == 1:
        data = (np.frombuffer(raw, np.uint8).astype(np.int32) - 128) * 256
    elif width == 2:
        data = np.frombuffer(raw, "<i2").astype(np.int32)
    elif width == 3:
        b = np.frombuffer(raw, np.uint8).reshape(-1, 3).astype(np.int32)
        data = ((b[:, 0] << 8) | (b[:, 1] << 16) | (b[:, 2] << 24)) >> 16
    elif width == 4:
        data = np.frombuffer(raw, "<i4").astype(np.int64) >> 16
    else:
        raise AudioReadError(f"{p}: unsupported sample width {width} bytes")
    data = data[: len(data) // channels * channels].reshape(-1, channels)
    return to_mono_16k(data, rate)


def _read_with_libsndfile(p: Path, why: str) -> np.ndarray:
    """A WAV file of the kinds ``wave`` refuses: the extensible header that recorders, DAWs
    and sox write for 24-bit, float or more than two channels, IEEE float, A-law, mu-law.
    A therapist records the wearer's takes with whatever device is at hand
    (``enroll --from-dir``). libsndfile (``soundfile``, installed with pyrnnoise) reads
    them; ``wave`` stays first, whose refusals of broken files are the tested ones. Float
    samples are untrusted like every input: NaN or infinity is refused, and values past
    full scale are clipped there (the clipping check then sees them), never wrapped."""
    import soundfile

    try:
        container = soundfile.info(str(p)).format
        if container in _WAV_CONTAINERS:
            x, rate = soundfile.read(str(p), dtype="float64", always_2d=True)
    except (RuntimeError, OSError, ValueError, TypeError) as exc:
        raise AudioReadError(f"{p}: not a readable WAV file ({why}; {exc})") from None
    if container not in _WAV_CONTAINERS:
        raise AudioReadError(f"{p}: not a WAV file ({container})")
    # (libsndfile itself refuses a header of no channels or no rate)
    if not np.isfinite(x).all():
        raise AudioReadError(f"{p}: samples that are not finite numbers (NaN or infinity)")
    data = np.round(np.clip(x, -1.0, 32767 / 32768) * 32768.0).astype(np.int32)
    return to_mono_16k(data, rate)


def write_wav(path: str | Path, samples: np.ndarray, rate_hz: int = SAMPLE_RATE_HZ) -> None:
    """Write mono int16 samples as a PCM WAV file."""
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate_hz)
        w.writeframes(np.asarray(samples, dtype="<i2").tobytes())


def split_frames(samples: np.ndarray) -> Iterator[np.ndarray]:
    """Cut a signal into frames; the last partial frame is zero-padded (so no audio is lost)."""
    n = len(samples)
    for start in range(0, n, FRAME_SAMPLES):
        frame = samples[start : start + FRAME_SAMPLES]
        if len(frame) < FRAME_SAMPLES:
            frame = np.pad(frame, (0, FRAME_SAMPLES - len(frame)))
        yield frame


class ArraySource:
    """Frames from a signal already in memory (tests, evaluation, generated audio)."""

    def __init__(self, samples: np.ndarray, name: str = "<array>") -> None:
        self.samples = np.asarray(samples, dtype=np.int16)
        self.name = name

    @property
    def duration_s(self) -> float:
        return len(self.samples) / SAMPLE_RATE_HZ

    def frames(self) -> Iterator[np.ndarray]:
        return split_frames(self.samples)


class WavFileSource(ArraySource):
    """Frames from a WAV file, converted to 16 kHz mono at open time (errors surface early)."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(read_wav(path), name=str(path))


class RawStreamSource:
    """Frames from headerless 16 kHz mono signed 16-bit little-endian PCM (e.g. stdin, arecord).

    A pipe delivers arbitrary chunk sizes, so bytes are buffered until a whole frame exists.
    """

    def __init__(self, stream: BinaryIO | None = None, name: str = "<stdin>") -> None:
        self.stream = stream if stream is not None else sys.stdin.buffer
        self.name = name

    def frames(self) -> Iterator[np.ndarray]:
        frame_bytes = FRAME_SAMPLES * 2
        pending = b""
        read = getattr(self.stream, "read1", self.stream.read)
        while True:
            chunk = read(frame_bytes * 8)
            if not chunk:
                break
            pending += chunk
            usable = len(pending) // frame_bytes * frame_bytes
            for start in range(0, usable, frame_bytes):
                yield np.frombuffer(pending[start : start + frame_bytes], "<i2").astype(np.int16)
            pending = pending[usable:]
        if len(pending) >= 2:
            tail = np.frombuffer(pending[: len(pending) // 2 * 2], "<i2").astype(np.int16)
            yield np.pad(tail, (0, FRAME_SAMPLES - len(tail)))
