"""Plays prompts into the headset: a queue in front of a callback-driven output stream.

The audio device pulls samples (``fill``, called from PortAudio's callback thread every
block), so there is no blocking write anywhere: ``play`` only swaps a reference under a lock
and returns, and the first samples of a prompt leave with the next block (10 ms blocks). The
device clock also counts the echo tail: the recogniser is told the appliance is sounding
(``sounding``) while a prompt plays and for ``echo_tail_s`` of device time after it, so the
tail is right whether the device runs in real time or a test drives it faster.

Ordering: a new decision cuts the prompt before it short (the wearer wants the newest state,
not a backlog), except that a safety prompt is never cut by an ordinary one (that one waits
behind it). ``cut`` (the wake word was heard) silences everything at once: the wearer is
talking. Cuts fade over 5 ms rather than click.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from appliance.feedback.outcomes import URGENT
from appliance.feedback.prompt_bank import PromptBank

log = logging.getLogger(__name__)

FADE_S = 0.005
#: While the wearer talks over a prompt (an utterance opened during it), the prompt goes on
#: this much quieter until the utterance ends, or stops if the wake word is heard.
DUCK_DB = -20.0
MAX_QUEUED = 3
HISTORY = 256
#: Blocks of output whose loudest is the echo reference: covers the output -> microphone
#: delay (device buffers, 10-60 ms) without knowing it exactly.
REFERENCE_BLOCKS = 8


@dataclass
class PlayedPrompt:
    """One prompt's life: the demo's report and the latency benchmark read these."""

    outcome: str
    decided_s: float | None  # the decision (sender's monotonic clock), if known
    requested_s: float  # ``play`` was called (monotonic)
    first_sample_s: float | None = None  # its first samples were handed to the device
    device_sample: int | None = None  # position in the device stream where it began
    cut: bool = False  # ended early (a newer prompt, or the wake word)
    dropped: bool = False  # never played (queue full, or cut before it began)


class PromptPlayer:
    def __init__(self, bank: PromptBank, echo_tail_s: float = 0.3,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.bank = bank
        self.rate_hz = bank.rate_hz
        self.echo_tail_samples = round(echo_tail_s * bank.rate_hz)
        self._fade = max(1, round(FADE_S * bank.rate_hz))
        self._clock = clock
        self._lock = threading.Lock()
        self._current: tuple[PlayedPrompt, np.ndarray] | None = None
        self._pos = 0
        self._fade_left = 0  # > 0: fading out the current prompt, then it ends
        self._duck_gain = 1.0
        self._queue: deque[tuple[PlayedPrompt, np.ndarray]] = deque()
        self._device_samples = 0
        self._last_sound_sample = -(10**12)  # device position of the last non-silent sample
        self._levels: deque[float] = deque([0.0] * REFERENCE_BLOCKS, maxlen=REFERENCE_BLOCKS)
        self.history: deque[PlayedPrompt] = deque(maxlen=HISTORY)
        #: Set by the output edge while a device pulls samples. Without one nothing plays,
        #: and nothing is queued to wait for a device that may never come.
        self.output_available = False

    # -- control (any thread) ---------------------------------------------------------------
    def play(self, outcome: str, decided_s: float | None = None) -> PlayedPrompt | None:
        """Queue ``outcome``'s prompt per the ordering rules; never blocks on audio."""
        if outcome not in self.bank.sounds:
            log.warning("feedback: no prompt for %r; not played", outcome)
            return None
        item = PlayedPrompt(outcome, decided_s, self._clock())
        entry = (item, self.bank.sounds[outcome])
        with self._lock:
            self.history.append(item)
            if not self.output_available:
                item.dropped = True
                return item
            current = self._current
            if current is not None and current[0].outcome in URGENT and outcome not in URGENT:
                self._queue.append(entry)  # a safety message finishes first
                while len(self._queue) > MAX_QUEUED:
                    self._queue.popleft()[0].dropped = True
                return item
            for old, _ in self._queue:
                old.dropped = True
            self._queue.clear()
            self._queue.append(entry)
            if current is not None:
                self._start_fade_locked()
        return item

    def cut(self) -> bool:
        """Silence the current prompt and drop the queued ones; True if something sounded."""
        with self._lock:
            for old, _ in self._queue:
                old.dropped = True
                old.cut = True
            self._queue.clear()
            if self._current is None:
                return False
            self._start_fade_locked()
            return True

    def duck(self, on: bool) -> None:
        """Quieter while the wearer speaks over a prompt (the pipeline calls this when an
        utterance opens during one, and again when it ends)."""
        with self._lock:
            self._duck_gain = 10.0 ** (DUCK_DB / 20.0) if on else 1.0

    def _start_fade_locked(self) -> None:
        assert self._current is not None
        if self._fade_left == 0:
            self._fade_left = self._fade
            self._current[0].cut = True

    # -- what the recogniser asks ---------------------------------------------------------
    def sounding(self) -> bool:
        """A prompt plays now, or ended less than the echo tail ago (device time)."""
        with self._lock:
            return (self._current is not None or bool(self._queue)
                    or self._device_samples - self._last_sound_sample <= self.echo_tail_samples)

    def reference_db(self) -> float:
        """The loudest recent output block (dB re 1 LSB^2): what the microphone may be
        hearing of the appliance now (speech.echo_gate)."""
        with self._lock:
            return max(self._levels)

    @property
    def device_samples(self) -> int:
        return self._device_samples

    # -- the device's callback --------------------------------------------------------------
    def fill(self, out: np.ndarray) -> None:
        """Write the next ``len(out)`` int16 samples into ``out`` (PortAudio's callback)."""
        n = len(out)
        out[:] = 0
        with self._lock:
            written = 0
            while written < n:
                if self._current is None:
                    if not self._queue:
                        break
                    item, sound = self._queue.popleft()
                    item.first_sample_s = self._clock()
                    item.device_sample = self._device_samples + written
                    self._current, self._pos, self._fade_left = (item, sound), 0, 0
                item, sound = self._current
                take = min(n - written, len(sound) - self._pos)
                if self._fade_left:
                    take = min(take, self._fade_left)
                chunk = sound[self._pos:self._pos + take]
                if self._fade_left:
                    done = self._fade - self._fade_left
                    gains = self._duck_gain * (1.0 - (np.arange(done, done + take) + 1)
                                               / self._fade)
                    out[written:written + take] = np.rint(chunk * gains).astype(np.int16)
                    self._fade_left -= take
                elif self._duck_gain != 1.0:
                    out[written:written + take] = np.rint(chunk * self._duck_gain).astype(
                        np.int16)
                else:
                    out[written:written + take] = chunk
                written += take
                self._pos += take
                if self._pos >= len(sound) or (item.cut and self._fade_left == 0):
                    self._current = None
                    self._fade_left = 0
            if written:
                self._last_sound_sample = self._device_samples + written
                x = out[:written].astype(np.float32)
                self._levels.append(10.0 * math.log10(float(np.mean(x * x)) * written / n
                                                      + 1.0))
            else:
                self._levels.append(0.0)
            self._device_samples += n
