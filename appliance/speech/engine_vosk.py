"""Vosk engine: Kaldi with a grammar of the command phrases plus "[unk]", word confidences on.

Models are not on PyPI and cannot be downloaded on the device: ``exovoice models install``
puts one in the models directory, and a missing model is a one-line error naming that command.
Grammar mode is known to report in-grammar words with confidence near 1.0 for out-of-grammar
speech (vosk-api issues 1339 and 741), so "[unk]" is the main way out and the wake word gate
and the NLU threshold do the rest.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ
from appliance.speech.grammar import CommandVocabulary, vosk_grammar
from appliance.speech.recognizer import EngineUnavailable, Transcript, Word

log = logging.getLogger(__name__)


def resolve_vosk_model(models_dir: Path | None, name: str) -> Path:
    """The model folder, or EngineUnavailable naming the install command."""
    path = Path(name) if name and Path(name).is_absolute() else (
        (models_dir or Path(".")) / name)
    if not name or (not (path / "am").is_dir() and not (path / "conf").is_dir()):
        raise EngineUnavailable(
            f"Vosk model not found at {path}; install it with "
            "`exovoice models install PATH_OR_URL --sha256 HEX`"
        )
    return path


class VoskRecognizer:
    engine = "vosk"

    def __init__(self, vocab: CommandVocabulary, model_path: Path) -> None:
        try:
            import vosk
        except ImportError as exc:
            raise EngineUnavailable(f"vosk is not installed: {exc}") from None
        vosk.SetLogLevel(-1)
        try:
            self._model = vosk.Model(str(model_path))
        except Exception as exc:
            raise EngineUnavailable(f"cannot load Vosk model {model_path}: {exc}") from None
        self._vosk = vosk
        self.vocab = vocab
        self.grammar = json.dumps(vosk_grammar(vocab))
        self._rec = self._new_recognizer()

    def _new_recognizer(self) -> Any:
        rec = self._vosk.KaldiRecognizer(self._model, SAMPLE_RATE_HZ, self.grammar)
        rec.SetWords(True)
        return rec

    def reset(self) -> None:
        self._rec = self._new_recognizer()

    def start(self) -> None:
        self._rec.Reset()
        self._partial: list[str] = []

    def feed(self, frame: np.ndarray) -> None:
        self._rec.AcceptWaveform(np.ascontiguousarray(frame, dtype="<i2").tobytes())

    def partial(self) -> list[str]:
        text = json.loads(self._rec.PartialResult()).get("partial", "")
        return [w for w in text.split() if w != "[unk]"]

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        del trailing_pause_s  # Vosk's search always ends; nothing to retry
        result = json.loads(self._rec.FinalResult())
        return transcript_from_vosk(result)


def transcript_from_vosk(result: dict) -> Transcript:
    """Vosk's JSON result -> Transcript; "[unk]" stays a word so the gate can see it."""
    words = []
    for item in result.get("result", []):
        words.append(Word(str(item.get("word", "")), float(item.get("conf", 0.0)),
                          float(item.get("start", 0.0)), float(item.get("end", 0.0))))
    if not words and result.get("text"):
        words = [Word(w, 0.0) for w in str(result["text"]).split()]
    return Transcript(tuple(words))
