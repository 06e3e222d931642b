"""The recognition engine interface: what every engine gives and takes.

An engine is streaming: ``start`` an utterance, ``feed`` 10 ms frames as the endpointer
releases them (so decoding overlaps speech and only a short finalisation remains after the end
of speech), ask for a ``partial`` hypothesis (the endpointer's adaptive hangover), ``finish``.
The engines import this module; the registry that builds them (``engines.py``) imports them,
lazily, so no engine imports the registry (only ``engine_fusion``, made of two others,
imports engines).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Word:
    text: str
    confidence: float  # 0..1 (posterior or engine confidence)
    start_s: float = 0.0  # relative to the utterance start
    end_s: float = 0.0


@dataclass(frozen=True)
class Transcript:
    words: tuple[Word, ...] = field(default_factory=tuple)

    @property
    def text(self) -> str:
        return " ".join(w.text for w in self.words)


class Recognizer(Protocol):
    engine: str

    def reset(self) -> None: ...

    def start(self) -> None: ...

    def feed(self, frame: np.ndarray) -> None: ...

    def partial(self) -> list[str]: ...

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        """End the utterance; ``trailing_pause_s``: how much of what was fed last is known
        to be pause (0 when the utterance was cut by the length limit or the stream's end)."""
        ...


class EngineUnavailable(RuntimeError):
    """The engine cannot be used here (e.g. the Vosk model is not installed): one line."""


@dataclass(frozen=True)
class PocketsphinxSettings:
    beam: float = 1e-30
    word_beam: float = 1e-20
    garbage_weight: float = 1e-2
    filler_prob: float = 1e-8
    wake_threshold: float = 1e-20  # keyword-spotting threshold verifying the wake word; 0: off
    retry_tail_s: float = 0.2  # second pass with this much trailing pause when no final state
