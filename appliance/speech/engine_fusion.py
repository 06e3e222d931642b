"""The ``fusion`` engine: PocketSphinx's grammar decoder, with the embedding engine's command
model as a second opinion on every utterance.

Why: on voices whose speech PocketSphinx decodes well it hears clean commands better than the
embedding model, but it maps any sound after "robot" to the nearest command ("robot, stand by
me" -> stand), which the embedding model refuses far more often (docs/wearers.md). So both
hear the same frames, and at the end of the utterance:

- the model is sure it was a command (its threshold and wake word verifier passed): its
  phrase wins;
- the model is sure it was no command (``none`` or "robot + other" with probability >=
  ``VETO_P``): nothing is reported, and the veto is logged with PocketSphinx's words;
- otherwise PocketSphinx's words stand.

The endpointer's partial hypothesis is PocketSphinx's, so its hangover logic is unchanged.
With a wearer profile the model is the wearer's.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from appliance.speech.command_model import NONE, WAKE_OTHER
from appliance.speech.engine_embedding import Decision, EmbeddingRecognizer
from appliance.speech.engine_pocketsphinx import PocketsphinxRecognizer
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.recognizer import PocketsphinxSettings, Transcript, Word

log = logging.getLogger(__name__)

VETO_P = 0.5


class FusionRecognizer:
    engine = "fusion"

    def __init__(self, vocab: CommandVocabulary, settings: PocketsphinxSettings,
                 model_dir: Path | None = None) -> None:
        self.model = EmbeddingRecognizer(vocab, model_dir)
        self.grammar = PocketsphinxRecognizer(vocab, settings)
        self.vocab = self.model.vocab  # with the model's "<other>" garbage word
        self.last: Decision | None = None

    def reset(self) -> None:
        self.grammar.reset()
        self.model.reset()

    def start(self) -> None:
        self.grammar.start()
        self.model.start()

    def feed(self, frame: np.ndarray) -> None:
        self.grammar.feed(frame)
        self.model.feed(frame)

    def partial(self) -> list[str]:
        return self.grammar.partial()

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        heard = self.grammar.finish(trailing_pause_s)
        decision = self.model.decide()
        self.model.reset()
        self.last = decision
        wake = self.model.wake_words
        if decision.label.startswith("wake:") and decision.words[: len(wake)] == wake:
            return Transcript(tuple(Word(w, decision.probability) for w in decision.words))
        if decision.label in (NONE, WAKE_OTHER) and decision.probability >= VETO_P \
                and heard.words:
            log.info("speech: fusion: the command model heard %s (p=%.2f): PocketSphinx's "
                     "%r refused", decision.label, decision.probability, heard.text)
            return Transcript()
        return heard
