"""Live capture from a headset through PortAudio (``sounddevice``), robust to unplugging.

sounddevice is imported lazily: it needs libportaudio2, which build and CI machines without
audio may lack, and nothing else in the speech stack should depend on it. A headset that is
unplugged mid-run must not end the voice process (the runtime would then see a dead voice
channel and stop the exoskeleton): errors are logged and the device is reopened with
exponential backoff, forever, while the caller keeps iterating.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from appliance.condition_log import ConditionLog
from appliance.speech.capture import (
    FRAME_SAMPLES,
    SAMPLE_RATE_HZ,
    AudioReadError,
    StreamResampler,
)

log = logging.getLogger(__name__)
#: A device reporting more than this is taken as a bad report, not opened.
MAX_DEVICE_RATE_HZ = 384_000


def _device_block(rate_hz: int) -> int:
    """Samples per read at the device's rate: 10 ms, as a frame is at 16 kHz."""
    return max(1, round(FRAME_SAMPLES * rate_hz / SAMPLE_RATE_HZ))


def load_sounddevice() -> Any:
    try:
        import sounddevice
    except (ImportError, OSError) as exc:  # OSError: PortAudio library missing
        raise AudioReadError(f"microphone unavailable: {exc} (install libportaudio2)") from None
    return sounddevice


def find_input_device(sd: Any, name: str) -> int | None:
    """Index of the first input device whose name contains ``name`` (case-insensitive).

    Empty name means the system default input. Matching by name, not index, because USB
    headsets change index between boots.
    """
    if not name:
        return None
    for index, info in enumerate(sd.query_devices()):
        if info.get("max_input_channels", 0) > 0 and name.lower() in str(info["name"]).lower():
            return index
    raise LookupError(f"no input device named like {name!r}")


def device_format(sd: Any, device: int | str | None, name: str = "", kind: str = "input",
                  rate_hz: int = SAMPLE_RATE_HZ) -> tuple[int, int]:
    """(rate, channels) to open ``device`` with in the direction ``kind`` ("input" or
    "output"): ``rate_hz`` (16 kHz, the pipeline's and the prompts' rate) mono when it takes
    that (most USB headsets do), else its own rate and up to two channels, for the caller to
    mix and resample. A headset opened by name is opened as the hardware device, without
    ALSA's converting plug, and some only record or play at 44.1 or 48 kHz, or only in
    stereo: without this the voice process would retry the microphone forever, play no
    feedback, and enrollment would fail at its first prompt.
    The device's own report is untrusted: a rate that is no plausible number is refused."""
    if kind not in ("input", "output"):
        raise ValueError(f"kind must be 'input' or 'output', not {kind!r}")
    check = sd.check_input_settings if kind == "input" else sd.check_output_settings
    try:
        check(device=device, channels=1, dtype="int16", samplerate=rate_hz)
        return rate_hz, 1
    except Exception as exc:  # PortAudioError / ValueError: these settings are refused
        info = sd.query_devices(device, kind)
        reported = float(info["default_samplerate"])
        if not (math.isfinite(reported) and 1000 <= reported <= MAX_DEVICE_RATE_HZ):
            raise LookupError(f"{kind} device reports a sample rate of {reported} Hz, "
                              f"and refused {rate_hz} Hz mono") from None
        rate = round(reported)
        channels = max(1, min(int(info[f"max_{kind}_channels"]), 2))
        log.info("%s %s: %d Hz mono refused (%s); %s at %d Hz, %d channel(s), resampled "
                 "%s %d Hz mono", "microphone" if kind == "input" else "headset output",
                 name or "default", rate_hz, exc, "recording" if kind == "input" else "playing",
                 rate, channels, "to" if kind == "input" else "from", rate_hz)
        return rate, channels


class MicrophoneSource:
    """Frames from a PortAudio input device, reopened with backoff when it fails."""

    def __init__(
        self,
        device_name: str = "",
        *,
        backoff_initial_s: float = 0.5,
        backoff_max_s: float = 10.0,
        backend: Any = None,
        sleep: Callable[[float], None] = time.sleep,
        max_reopen_attempts: int | None = None,
    ) -> None:
        self.device_name = device_name
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._backend = backend
        self._sleep = sleep
        self.max_reopen_attempts = max_reopen_attempts  # None: forever (the device case)
        self.failures = 0

    def _open(self, sd: Any) -> tuple[Any, int, int]:
        """The stream, its rate and its channel count (``device_format``), which
        ``_frames_of`` mixes down and resamples."""
        device = find_input_device(sd, self.device_name)
        rate, channels = device_format(sd, device, self.device_name)
        stream = sd.InputStream(
            samplerate=rate, blocksize=_device_block(rate), device=device, channels=channels,
            dtype="int16",
        )
        stream.start()
        return stream, rate, channels

    @staticmethod
    def _frames_of(stream: Any, rate: int, channels: int) -> Iterator[np.ndarray]:
        """16 kHz mono frames of ``FRAME_SAMPLES`` from the stream, resampled when it runs at
        another rate (soxr HQ as for files, about 30 ms of delay)."""
        block = _device_block(rate)
        resampler = None
        if rate != SAMPLE_RATE_HZ or channels != 1:
            resampler = StreamResampler(rate, SAMPLE_RATE_HZ)
        while True:
            data, overflowed = stream.read(block)
            if overflowed:
                log.warning("microphone overflow: audio was dropped")
            if resampler is None:  # the device's own 16 kHz mono: as read
                yield np.asarray(data, dtype=np.int16).reshape(-1)[:FRAME_SAMPLES]
                continue
            resampler.push(np.asarray(data, dtype=np.float32).reshape(-1, channels).mean(axis=1))
            while len(resampler) >= FRAME_SAMPLES:
                yield resampler.take(FRAME_SAMPLES)

    def frames(self) -> Iterator[np.ndarray]:
        sd = self._backend if self._backend is not None else load_sounddevice()
        delay_s = self.backoff_initial_s
        attempts = 0
        failing = ConditionLog(log, f"microphone {self.device_name or 'default input'} "
                               f"unavailable", level=logging.ERROR)
        while True:
            stream = None
            try:
                stream, rate, channels = self._open(sd)
                failing.cleared("reopened")
                log.info("microphone open: %s", self.device_name or "default input")
                delay_s = self.backoff_initial_s
                attempts = 0
                yield from self._frames_of(stream, rate, channels)
            except GeneratorExit:
                raise
            except Exception as exc:  # PortAudioError, LookupError, device gone
                self.failures += 1
                attempts += 1
                failing.failing(exc)
            finally:
                if stream is not None:
                    try:
                        stream.close()
                    except Exception as exc:
                        log.debug("closing failed stream: %s", exc)
            if self.max_reopen_attempts is not None and attempts > self.max_reopen_attempts:
                return
            self._sleep(delay_s)
            delay_s = min(delay_s * 2.0, self.backoff_max_s)
