"""The recognition engine interface, and the registry of engines.

An engine is streaming: ``start`` an utterance, ``feed`` 10 ms frames as the endpointer
releases them (so decoding overlaps speech and only a short finalisation remains after the end
of speech), ask for a ``partial`` hypothesis (the endpointer's adaptive hangover), ``finish``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from appliance.speech.grammar import CommandVocabulary

if TYPE_CHECKING:
    from appliance.speech.wake_name_check import WakeNameCheck
    from appliance.speech.wearer_templates import WearerTemplates

ENGINES: tuple[str, ...] = ("embedding", "pocketsphinx", "vosk", "fusion", "whisper")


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


def create_recognizer(
    engine: str, vocab: CommandVocabulary, *, models_dir: Path | None = None,
    vosk_model: str = "", pocketsphinx: PocketsphinxSettings | None = None,
    command_model_dir: Path | None = None, whisper_model_dir: Path | None = None,
    whisper_templates: WearerTemplates | None = None,
    whisper_voice_bank: WearerTemplates | None = None,
    whisper_name_check: WakeNameCheck | None = None,
    whisper_phrase_scores: bool = True,
    whisper_threads: int = 1,
) -> Recognizer:
    """``whisper_templates``: a wearer's ``WearerTemplates`` for the whisper engine;
    ``whisper_voice_bank``: other voices' (``voice_bank``), asked after a wearer's;
    ``whisper_name_check``: the wake word told from names like it (``wake_name_check``);
    ``whisper_phrase_scores``: phrases scored against the audio where nothing else gave a
    command; ``whisper_threads``: CTranslate2's threads per decoding."""
    if engine == "pocketsphinx":
        from appliance.speech.engine_pocketsphinx import PocketsphinxRecognizer

        return PocketsphinxRecognizer(vocab, pocketsphinx or PocketsphinxSettings())
    if engine == "embedding":
        from appliance.speech.engine_embedding import EmbeddingRecognizer

        return EmbeddingRecognizer(vocab, command_model_dir)
    if engine == "fusion":
        from appliance.speech.engine_fusion import FusionRecognizer

        return FusionRecognizer(vocab, pocketsphinx or PocketsphinxSettings(), command_model_dir)
    if engine == "whisper":
        from appliance.speech.engine_whisper import WhisperRecognizer

        return WhisperRecognizer(vocab, whisper_model_dir, templates=whisper_templates,
                                 voice_bank=whisper_voice_bank, name_check=whisper_name_check,
                                 phrase_scores=whisper_phrase_scores,
                                 threads=whisper_threads)
    if engine == "vosk":
        from appliance.speech.engine_vosk import VoskRecognizer, resolve_vosk_model

        return VoskRecognizer(vocab, resolve_vosk_model(models_dir, vosk_model))
    raise EngineUnavailable(f"unknown speech engine {engine!r} (choose {', '.join(ENGINES)})")
