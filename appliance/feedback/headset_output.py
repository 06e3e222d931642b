"""The headset's output channel: a PortAudio callback stream (``sounddevice``) that pulls
samples from a ``PromptPlayer``; and ``ClockedOutput``, the same pull at the same rate from a
thread, for machines without an audio device (the demo records what would have played).

A headset with no output channel, or one that cannot be opened, is logged once (and again
only as the doubling reminders of ``ConditionLog``) and the voice process goes on silent:
recognition and the LEDs do not depend on the earpiece. A stream that dies (headset
unplugged) is reopened every few seconds.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from appliance.condition_log import ConditionLog
from appliance.feedback.player import PromptPlayer
from appliance.speech.capture import StreamResampler

log = logging.getLogger(__name__)

BLOCK_S = 0.01
REOPEN_PERIOD_S = 5.0


def find_output_device(sd: Any, name: str) -> int | None:
    """Index of the first output device named like ``name``; None: the default output.

    Raises LookupError when no such device has an output channel (a headset whose playback
    interface is missing looks exactly like this)."""
    devices = list(sd.query_devices())
    if not name:
        default = sd.default.device[1] if hasattr(sd, "default") else None
        if default is None or default < 0 or not devices:
            raise LookupError("no default output device")
        if devices[default].get("max_output_channels", 0) < 1:
            raise LookupError("the default device has no output channel")
        return None
    for index, info in enumerate(devices):
        if (name.lower() in str(info.get("name", "")).lower()
                and info.get("max_output_channels", 0) > 0):
            return index
    raise LookupError(f"no output channel on a device named like {name!r}")


class DeviceRateFill:
    """The output callback for a headset that plays only at its own rate or in stereo: pulls
    the player in 10 ms blocks at the prompts' rate, resamples them (soxr HQ, a few ms of
    delay) and hands the device its rate on every channel. The player keeps counting its own
    samples, so its echo tail stays right in device time."""

    def __init__(self, player: PromptPlayer, rate_hz: int) -> None:
        self.player = player
        self._resampler = StreamResampler(player.rate_hz, rate_hz)
        self._block = np.zeros(round(BLOCK_S * player.rate_hz), dtype=np.int16)

    def __call__(self, outdata: np.ndarray, frames: int, _time: Any, _status: Any) -> None:
        while len(self._resampler) < frames:
            self.player.fill(self._block)
            self._resampler.push(self._block)
        samples = self._resampler.take(frames)
        if outdata.ndim == 2:
            outdata[:] = samples[:, None]
        else:
            outdata[:] = samples


class SoundDeviceOutput:
    """Keeps a callback OutputStream open on the headset, feeding it from ``player``."""

    def __init__(self, player: PromptPlayer, device_name: str = "", backend: Any = None
                 ) -> None:
        self.player = player
        self.device_name = device_name
        self._backend = backend
        self._stream: Any = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._keep_open, name="headset-output",
                                        daemon=True)
        self.opened = threading.Event()
        self._down = ConditionLog(log, f"headset output {device_name or '(default)'} "
                                  "unavailable: no sound feedback, the LEDs still show every "
                                  "decision", level=logging.WARNING)

    def start(self) -> SoundDeviceOutput:
        self._thread.start()
        return self

    def _callback(self, outdata: np.ndarray, frames: int, _time: Any, _status: Any) -> None:
        self.player.fill(outdata[:, 0] if outdata.ndim == 2 else outdata)

    def _open(self) -> Any:
        if self._backend is not None:
            sd = self._backend
        else:
            from appliance.speech.microphone import load_sounddevice

            sd = load_sounddevice()
        from appliance.speech.microphone import device_format

        device = find_output_device(sd, self.device_name)
        rate, channels = device_format(sd, device, self.device_name, "output",
                                       self.player.rate_hz)
        callback: Any = self._callback
        if (rate, channels) != (self.player.rate_hz, 1):
            callback = DeviceRateFill(self.player, rate)
        stream = sd.OutputStream(samplerate=rate, channels=channels, dtype="int16",
                                 blocksize=round(BLOCK_S * rate), latency="low",
                                 device=device, callback=callback)
        stream.start()
        return stream

    def _keep_open(self) -> None:
        while not self._stop.is_set():
            if self._stream is None or not getattr(self._stream, "active", True):
                self._close_stream()
                try:
                    self._stream = self._open()
                    self.player.output_available = True
                    self._down.cleared("open")
                    self.opened.set()
                except Exception as exc:  # PortAudioError, LookupError, AudioReadError
                    self._down.failing(exc)
            self._stop.wait(REOPEN_PERIOD_S)

    def _close_stream(self) -> None:
        self.player.output_available = False
        if self._stream is not None:
            try:
                self._stream.close()
            except Exception as exc:
                log.debug("closing the output stream: %s", exc)
            self._stream = None

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._close_stream()


class ClockedOutput:
    """Pulls ``player`` at the device rate from a thread and keeps what it pulled (the demo's
    "what would have played" WAV on a machine without an audio device)."""

    def __init__(self, player: PromptPlayer, record: bool = True) -> None:
        self.player = player
        self.block = round(BLOCK_S * player.rate_hz)
        self.record = record
        self.blocks: list[np.ndarray] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="clocked-output", daemon=True)

    def start(self) -> ClockedOutput:
        self.player.output_available = True
        self._thread.start()
        return self

    def _run(self) -> None:
        period = BLOCK_S
        next_t = time.monotonic()
        while not self._stop.is_set():
            buf = np.zeros(self.block, dtype=np.int16)
            self.player.fill(buf)
            if self.record:
                self.blocks.append(buf)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -1.0:  # stalled for a second: do not try to catch up in a burst
                next_t = time.monotonic()

    def samples(self) -> np.ndarray:
        return np.concatenate(self.blocks) if self.blocks else np.zeros(0, np.int16)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
