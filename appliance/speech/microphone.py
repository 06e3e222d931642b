"""Live capture from a headset through PortAudio (``sounddevice``), robust to unplugging.

sounddevice is imported lazily: it needs libportaudio2, which build and CI machines without
audio may lack, and nothing else in the speech stack should depend on it. A headset that is
unplugged mid-run must not end the voice process (the runtime would then see a dead voice
channel and stop the exoskeleton): errors are logged and the device is reopened with
exponential backoff, forever, while the caller keeps iterating.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from appliance.condition_log import ConditionLog
from appliance.speech.capture import FRAME_SAMPLES, SAMPLE_RATE_HZ, AudioReadError

log = logging.getLogger(__name__)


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

    def _open(self, sd: Any) -> Any:
        device = find_input_device(sd, self.device_name)
        stream = sd.InputStream(
            samplerate=SAMPLE_RATE_HZ, blocksize=FRAME_SAMPLES, device=device, channels=1,
            dtype="int16",
        )
        stream.start()
        return stream

    def frames(self) -> Iterator[np.ndarray]:
        sd = self._backend if self._backend is not None else load_sounddevice()
        delay_s = self.backoff_initial_s
        attempts = 0
        failing = ConditionLog(log, f"microphone {self.device_name or 'default input'} "
                               f"unavailable", level=logging.ERROR)
        while True:
            stream = None
            try:
                stream = self._open(sd)
                failing.cleared("reopened")
                log.info("microphone open: %s", self.device_name or "default input")
                delay_s = self.backoff_initial_s
                attempts = 0
                while True:
                    data, overflowed = stream.read(FRAME_SAMPLES)
                    if overflowed:
                        log.warning("microphone overflow: audio was dropped")
                    yield np.asarray(data, dtype=np.int16).reshape(-1)[:FRAME_SAMPLES]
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
