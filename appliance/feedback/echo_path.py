"""The headset's earpiece-to-microphone path, simulated, for tests and evaluation: what the
player hands to the device reaches the microphone ``delay_s`` later and ``leak_db`` down,
added to what the microphone hears anyway.

This is how "the recogniser does not act on the appliance's own prompts" is shown without a
headset: the real player, the real prompts and the real pipeline, with only the air between
earpiece and microphone replaced by a delay and a gain. A closed-back headset with a boom
microphone leaks roughly 30-40 dB; -20 dB is a pessimistic default, -10 dB a stress case.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from appliance.feedback.outcomes import NOT_UNDERSTOOD, WAKE
from appliance.feedback.player import PromptPlayer
from appliance.speech.capture import FRAME_SAMPLES, SAMPLE_RATE_HZ, to_pcm16

DEFAULT_LEAK_DB = -20.0
DEFAULT_DELAY_S = 0.03


class EchoPath:
    def __init__(self, player: PromptPlayer, leak_db: float = DEFAULT_LEAK_DB,
                 delay_s: float = DEFAULT_DELAY_S) -> None:
        if player.rate_hz != SAMPLE_RATE_HZ:
            raise ValueError("the simulated path needs prompts at the capture rate")
        self.player = player
        self.gain = 10.0 ** (leak_db / 20.0)
        n = max(0, round(delay_s * SAMPLE_RATE_HZ / FRAME_SAMPLES))
        self._line: deque[np.ndarray] = deque(np.zeros(FRAME_SAMPLES, np.int16)
                                              for _ in range(n))
        player.output_available = True

    def mix(self, frames: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
        """The microphone frames with the player's output added; pulls the player once per
        10 ms frame, like a device running at the capture's clock."""
        for frame in frames:
            out = np.zeros(FRAME_SAMPLES, np.int16)
            self.player.fill(out)
            self._line.append(out)
            echo = self._line.popleft()
            mixed = frame.astype(np.float32) + echo.astype(np.float32) * self.gain
            yield to_pcm16(mixed)


def simulated_outcome(event: Any) -> str | None:
    """What would be played after an utterance event: the voice process's own outcome, or
    for a command the motion process's answer, taken as accepted (the evaluation has no
    motion process; an accepted and a refused prompt are the same kind of sound)."""
    if event.intent is not None:
        return f"accepted.{event.intent}"
    if event.reason == "wake_word_only":
        return WAKE
    if event.wake_word and event.reason in ("nlu_none", "low_confidence", "unexpected_words"):
        return NOT_UNDERSTOOD
    return None


def background_pad(samples: np.ndarray, seconds: float) -> np.ndarray:
    """``seconds`` of the file's own background, to let a prompt finish after the file: its
    quietest 200 ms (the background, wherever the speech is) repeated."""
    win = int(0.2 * SAMPLE_RATE_HZ)
    n = int(seconds * SAMPLE_RATE_HZ)
    if len(samples) < win:
        return np.zeros(n, np.int16)
    x = samples.astype(np.float64)
    energy = np.convolve(x * x, np.ones(win), mode="valid")[::FRAME_SAMPLES]
    start = int(np.argmin(energy)) * FRAME_SAMPLES
    return np.resize(samples[start:start + win], n).astype(np.int16)
