"""Utterance endpointing from a per-frame speech score (RNNoise's speech probability).

A hysteresis detector: an utterance starts after ``start_frames`` consecutive frames above
``start_threshold`` (so a single click does not open one) and includes ``preroll_s`` of audio
before that point (onsets are quiet; cutting them costs the first phoneme of "robot"). It ends
after a hangover of frames below ``end_threshold``. The hangover is adaptive: the pipeline can
report that what has been heard so far already forms a complete command, and then a short
hangover is enough; otherwise (e.g. after "robot," and a pause) the long one is used so a
natural pause does not split the wake word from its command. ``max_utterance_s`` bounds an
utterance that never ends (continuous babble), so the recogniser's work stays bounded.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from appliance.speech.capture import FRAME_DURATION_S


@dataclass(frozen=True)
class EndpointConfig:
    start_threshold: float = 0.6
    end_threshold: float = 0.35
    start_frames: int = 3
    preroll_s: float = 0.3
    hangover_complete_s: float = 0.1
    hangover_incomplete_s: float = 0.5
    max_utterance_s: float = 5.0
    min_speech_s: float = 0.1  # shorter bursts are dropped, not decoded
    noise_floor_window_s: float = 1.0  # see appliance.speech.vad
    noise_floor_margin_db: float = 3.0  # 0 disables the level gate


class EndpointEvent(Enum):
    START = "start"  # frames: preroll + onset frames
    AUDIO = "audio"  # frames: one frame inside the utterance
    END = "end"  # frames: none; the utterance is complete
    DISCARD = "discard"  # too short: the consumer drops what it was given


@dataclass(frozen=True)
class EndpointOutput:
    event: EndpointEvent
    frames: list[np.ndarray]
    speech_end_frame: int = -1  # index (in frames pushed) of the last frame judged speech
    reason: str = ""


class Endpointer:
    def __init__(self, config: EndpointConfig, is_complete: Callable[[], bool] | None = None):
        self.config = config
        self.is_complete = is_complete or (lambda: False)
        self._preroll: deque[np.ndarray] = deque(maxlen=max(1, round(config.preroll_s /
                                                                        FRAME_DURATION_S)))
        self._hangover_complete = max(1, round(config.hangover_complete_s / FRAME_DURATION_S))
        self._hangover_incomplete = max(1, round(config.hangover_incomplete_s / FRAME_DURATION_S))
        self._max_frames = max(1, round(config.max_utterance_s / FRAME_DURATION_S))
        self._min_speech = max(1, round(config.min_speech_s / FRAME_DURATION_S))
        self.reset()

    def reset(self) -> None:
        self._preroll.clear()
        self.frame_index = -1
        self.in_utterance = False
        self._above = 0
        self._below = 0
        self._utt_frames = 0
        self._speech_frames = 0
        self._last_speech = -1
        self._complete = False

    def push(self, frame: np.ndarray, score: float) -> list[EndpointOutput]:
        self.frame_index += 1
        c = self.config
        if not self.in_utterance:
            self._preroll.append(frame)
            self._above = self._above + 1 if score >= c.start_threshold else 0
            if self._above >= c.start_frames:
                self.in_utterance = True
                self._utt_frames = len(self._preroll)
                self._speech_frames = self._above
                self._below = 0
                self._last_speech = self.frame_index
                frames = list(self._preroll)
                self._preroll.clear()
                return [EndpointOutput(EndpointEvent.START, frames)]
            return []
        self._utt_frames += 1
        out = [EndpointOutput(EndpointEvent.AUDIO, [frame])]
        if score >= c.end_threshold:
            self._below = 0
            self._speech_frames += 1
            self._last_speech = self.frame_index
        else:
            self._below += 1
        reason = ""
        if self._below > 0:
            # Asked on every frame of the pause, not once at its start: the decoder commits
            # the last word only after a few frames of silence, so at the first quiet frame
            # the partial often still lacks it ("robot" while "robot stop" was said), and the
            # utterance waited the long hangover. A partial costs about 10 us (measured).
            self._complete = self.is_complete()
            needed = self._hangover_complete if self._complete else self._hangover_incomplete
            if self._below >= needed:
                reason = "silence"
        if not reason and self._utt_frames >= self._max_frames:
            reason = "max_length"
        if reason:
            event = (EndpointEvent.END if self._speech_frames >= self._min_speech
                     else EndpointEvent.DISCARD)
            out.append(EndpointOutput(event, [], self._last_speech, reason))
            self.in_utterance = False
            self._above = 0
            self._below = 0
        return out

    def flush(self) -> list[EndpointOutput]:
        """End of stream: close an open utterance (a file that ends mid-command)."""
        if not self.in_utterance:
            return []
        self.in_utterance = False
        event = EndpointEvent.END if self._speech_frames >= self._min_speech else (
            EndpointEvent.DISCARD)
        return [EndpointOutput(event, [], self._last_speech, "end_of_stream")]
