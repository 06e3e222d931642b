"""The acceptance rule applied after either engine: threshold plus known-word coverage.

Snips (and so the built-in engine's ``decide``) always returns its best class. The None class
only wins when a sentence looks like the noise text, so an ordinary sentence that shares one
word with a command becomes that command: "stand by me" -> stand, "slow and steady" ->
slow_down. For an exoskeleton that is the dangerous direction. Two checks turn such results
into "no command":

- coverage: the share of the sentence's content words (not stop words) that occur in the
  training phrases at all. The probability is multiplied by its square, so every unknown word
  weakens a decision strongly ("stand up comedy": 2 known of 3 -> 4/9 of the probability).
- threshold: the resulting score must reach ``threshold``.

The same rule wraps both engines, so their final decisions stay comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

from appliance.speech.nlu.dataset import Dataset
from appliance.speech.nlu.text import normalize, tokenize_light

# A decision must be at least this sure after the coverage factor (tuned on the held-out
# variants of benchmarks/nlu_bench.py; see docs/nlu.md).
DEFAULT_THRESHOLD = 0.5
_SYMBOLS = frozenset("!?$%&")


@dataclass(frozen=True)
class AcceptanceRule:
    """Turns an engine's raw (intent, probability) into the decision the appliance acts on."""

    vocabulary: frozenset[str]
    stop_words: frozenset[str]
    threshold: float = DEFAULT_THRESHOLD

    @classmethod
    def for_dataset(
        cls, dataset: Dataset, stop_words: frozenset[str], threshold: float
    ) -> AcceptanceRule:
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be within [0, 1], got {threshold}")
        vocabulary = frozenset(
            normalize(token)
            for phrases in dataset.intents.values()
            for phrase in phrases
            for token in tokenize_light(phrase)
        )
        return cls(vocabulary=vocabulary, stop_words=stop_words, threshold=threshold)

    def coverage(self, text: str) -> float:
        """Share of content words of ``text`` that the training phrases contain (1.0 if none)."""
        words = [normalize(t) for t in tokenize_light(text) if t not in _SYMBOLS]
        content = [w for w in words if w not in self.stop_words]
        if not content:
            return 1.0
        return sum(w in self.vocabulary for w in content) / len(content)

    def apply(self, text: str, intent: str | None, probability: float) -> tuple[str | None, float]:
        """(intent, probability) after coverage and threshold; None means no command."""
        if intent is None:
            return None, probability
        score = probability * self.coverage(text) ** 2
        if score < self.threshold or score <= 0.0:
            return None, 1.0 - score
        return intent, score
