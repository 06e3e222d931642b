"""The registry of recognition engines: a name in ``[speech] engine`` -> a ``Recognizer``.

Each engine is imported only when it is chosen, so the voice process loads one engine's
native libraries and models (PocketSphinx, onnxruntime, CTranslate2), not all of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from appliance.speech.grammar import CommandVocabulary
from appliance.speech.recognizer import EngineUnavailable, PocketsphinxSettings, Recognizer

if TYPE_CHECKING:
    from appliance.speech.wake_name_check import WakeNameCheck
    from appliance.speech.wearer_templates import WearerTemplates

ENGINES: tuple[str, ...] = ("embedding", "pocketsphinx", "vosk", "fusion", "whisper")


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
