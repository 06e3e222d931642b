"""The pipeline's output: one ``UtteranceEvent`` per utterance, handed to a ``Publisher``.

Every utterance produces an event, also those that give no intent (``intent`` is None and
``reason`` says why), so a log of events is a complete record of what the device heard.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field
from typing import Protocol, TextIO


@dataclass(frozen=True)
class Timings:
    """Seconds. ``audio_*`` are positions in the input stream, ``*_ms`` are processing times."""

    audio_start_s: float
    audio_end_s: float  # last frame judged speech by the endpointer
    decided_at_s: float  # stream position when the endpointer closed the utterance
    finalize_ms: float  # CPU ms of recogniser finalisation + wake word + NLU after that point
    latency_ms: float  # decided_at - audio_end + finalize: end of speech -> event


@dataclass(frozen=True)
class UtteranceEvent:
    text: str  # everything recognised ("" if nothing)
    intent: str | None  # one of the intent names, or None: no command
    confidence: float  # 0..1: min(word confidence, NLU probability) for a command
    engine: str  # recognition engine
    timings: Timings
    command_text: str = ""  # what the NLU saw (wake word stripped)
    wake_word: bool = False  # the wake word was heard (or armed from the previous utterance)
    reason: str = ""  # why there is no intent: no_wake_word, low_confidence, nlu_none, ...
    nlu_engine: str = ""
    word_confidences: dict[str, float] = field(default_factory=dict)
    heard: str = ""  # the audio the recogniser heard: "denoised" or "raw" (chosen per utterance)

    def to_dict(self) -> dict:
        return asdict(self)


class Publisher(Protocol):
    def publish(self, event: UtteranceEvent) -> None: ...


class JsonlPublisher:
    """One JSON object per line (stdout by default), flushed so a pipe reader sees it now."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stdout

    def publish(self, event: UtteranceEvent) -> None:
        self.stream.write(json.dumps(event.to_dict(), sort_keys=True) + "\n")
        self.stream.flush()


class ListPublisher:
    """Keeps events in memory (evaluation, tests, the demo)."""

    def __init__(self) -> None:
        self.events: list[UtteranceEvent] = []

    def publish(self, event: UtteranceEvent) -> None:
        self.events.append(event)
