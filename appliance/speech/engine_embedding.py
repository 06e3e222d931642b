"""The ``embedding`` engine: pretrained speech embedding + trained command model.

It speaks the same ``Recognizer`` interface as the grammar decoders, so the wake word gate,
the NLU, the endpointer and the evaluation treat it like them: its "transcript" is the
phrase the model heard, in words the NLU maps back to the intent:

- ``wake:<intent>`` above that intent's threshold, with the wake word verifier agreeing ->
  "robot <canonical phrase>"; the verifier disagreeing -> the phrase without the wake word;
- ``bare:<intent>`` -> "<canonical phrase>" without the wake word (the gate refuses it,
  unless "robot" alone armed it just before);
- ``wake_only`` -> "robot" (arms the gate);
- ``wake_other`` -> "robot <other>" (the gate refuses it: ``unexpected_words``);
- ``none``, or a command below its threshold -> nothing.

Confidences are the model's probability, so the gate's ``min_word_confidence`` and the
event's ``confidence`` keep their meaning. The embedding is computed while the wearer
speaks (80 ms steps); ``partial`` classifies what has arrived so far, which lets the
endpointer close a complete command after its short hangover.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from appliance.speech.command_model import (
    NONE,
    WAKE_ONLY,
    WAKE_OTHER,
    CommandModel,
    CommandModelError,
    load_command_model,
    pool_features,
)
from appliance.speech.grammar import CommandVocabulary, normalize_words
from appliance.speech.recognizer import EngineUnavailable, Transcript, Word
from appliance.speech.speech_embedding import (
    FrontEndModels,
    FrontEndUnavailable,
    StreamingEmbedder,
    shared_models,
)

log = logging.getLogger(__name__)
OTHER_TOKEN = "<other>"  # what "robot + non-command" reads as; a garbage word of the gate


@dataclasses.dataclass(frozen=True)
class Decision:
    label: str  # the winning class
    probability: float
    words: tuple[str, ...]  # the transcript it stands for ("" when nothing)


class EmbeddingRecognizer:
    engine = "embedding"

    def __init__(self, vocab: CommandVocabulary, model_dir: Path | None = None,
                 *, front_end: FrontEndModels | None = None) -> None:
        try:
            self.model: CommandModel = load_command_model(model_dir)
            models = front_end or shared_models()
        except (CommandModelError, FrontEndUnavailable) as exc:
            raise EngineUnavailable(str(exc)) from None
        wake = vocab.wake_word.split()
        self.wake_words = tuple(wake)
        phrases = set(vocab.phrases)
        for intent, phrase in self.model.canonical.items():
            words = " ".join(normalize_words(phrase))
            if words not in phrases:
                raise EngineUnavailable(
                    f"command model's phrase {phrase!r} for {intent!r} is not a command of "
                    "the intents file: the model was trained for other commands")
        if vocab.wake_word != self.model.info.get("training", {}).get("wake_word", "robot"):
            raise EngineUnavailable(f"command model was trained for another wake word than "
                                    f"{vocab.wake_word!r}")
        # The gate refuses "robot <other>" as unexpected words.
        self.vocab = dataclasses.replace(vocab, garbage=(*vocab.garbage, OTHER_TOKEN))
        self.embedder = StreamingEmbedder(models)
        self._cache: tuple[int, Decision] | None = None
        self.last: Decision | None = None

    def reset(self) -> None:
        self.embedder.reset()
        self._cache = None

    def start(self) -> None:
        self.reset()

    def feed(self, frame: np.ndarray) -> None:
        self.embedder.push(frame)

    def decide(self) -> Decision:
        """Classify everything fed since ``start`` (cached per embedding count)."""
        # Asked on every pause frame: classify only when an 80 ms step added an embedding.
        n = self.embedder.count
        if self._cache is not None and self._cache[0] == n:
            return self._cache[1]
        if n == 0:
            decision = Decision(NONE, 1.0, ())
        else:
            feats = pool_features(self.embedder.embeddings)
            p = self.model.probabilities(feats)
            k = int(np.argmax(p))
            decision = self._words_for(self.model.classes[k], float(p[k]),
                                       float(self.model.wake_probability(feats)))
        self._cache = (n, decision)
        return decision

    def _words_for(self, label: str, prob: float, p_wake: float) -> Decision:
        m = self.model
        if label.startswith("wake:"):
            intent = label.split(":", 1)[1]
            if prob < m.thresholds[intent]:
                return Decision(label, prob, ())
            command = tuple(normalize_words(m.canonical[intent]))
            if p_wake < m.wake_threshold:
                # The command also needs the wake word verifier, which hears only the start
                # of the utterance; without it the command reads as said without the wake
                # word (the gate refuses it unless "robot" alone armed it just before).
                log.info("speech: embedding engine heard %s at p=%.2f but the wake word "
                         "verifier only p=%.2f (< %.2f): no wake word", label, prob, p_wake,
                         m.wake_threshold)
                return Decision(label, prob, command)
            return Decision(label, prob, (*self.wake_words, *command))
        if label.startswith("bare:"):
            intent = label.split(":", 1)[1]
            return Decision(label, prob, tuple(normalize_words(m.canonical[intent])))
        if label == WAKE_ONLY:
            return Decision(label, prob, self.wake_words)
        if label == WAKE_OTHER:
            return Decision(label, prob, (*self.wake_words, OTHER_TOKEN))
        return Decision(label, prob, ())

    def partial(self) -> list[str]:
        return list(self.decide().words)

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        decision = self.decide()
        self.last = decision
        if decision.label.startswith("wake:") and not decision.words:
            log.info("speech: embedding engine heard %s at p=%.2f, below its threshold %.2f: "
                     "refused", decision.label, decision.probability,
                     self.model.thresholds[decision.label.split(':', 1)[1]])
        words = tuple(Word(w, decision.probability) for w in decision.words)
        self.reset()
        return Transcript(words)
