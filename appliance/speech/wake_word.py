"""The wake word gate: no intent without "robot" (configurable) heard before the command.

This is what kept the paper's system from walking off on "hello" heard as "slow". The gate
takes the recogniser's words, finds the wake word, and returns only what follows it (fillers
and unknown-word markers removed) for the NLU. Speech without the wake word never reaches the
NLU. An utterance that is the wake word alone ("robot," ... pause) arms the gate for
``window_s``: the next utterance in that window is taken as the command, once.
Both the wake word and every command word must have at least ``min_confidence``.

While the appliance itself is sounding (a spoken confirmation in the headset, see
appliance.feedback), an utterance is the appliance's own voice unless it carries the wake
word: the prompts never contain it (the prompt list refuses it), and several of them are
command words ("walking", "stopping"). Such an utterance is refused as ``own_prompt`` and
leaves an armed window as it was, with one exception: "stop" in an armed window still stops,
because the wearer must be able to stop over any prompt and a stop can only slow the
exoskeleton down.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from appliance.speech.grammar import FILLER_WORDS
from appliance.speech.recognizer import Transcript, Word

UNKNOWN_MARKERS = ("[unk]", "<unk>")


@dataclass(frozen=True)
class GateDecision:
    passed: bool
    command_words: tuple[Word, ...]
    reason: str  # "" when passed
    woke: bool  # the wake word was heard (or the gate was armed)

    @property
    def command_text(self) -> str:
        return " ".join(w.text for w in self.command_words)


class WakeWordGate:
    def __init__(
        self, wake_word: str = "robot", *, window_s: float = 3.0, min_confidence: float = 0.5,
        fillers: tuple[str, ...] = FILLER_WORDS, garbage: tuple[str, ...] = (),
    ) -> None:
        self.wake = tuple(wake_word.lower().split())
        if not self.wake:
            raise ValueError("empty wake word")
        self.window_s = window_s
        self.min_confidence = min_confidence
        self.ignorable = set(fillers) | set(UNKNOWN_MARKERS)
        self.garbage = set(garbage)
        self._armed_until_s: float | None = None

    def reset(self) -> None:
        self._armed_until_s = None

    def _find_wake(self, words: list[Word]) -> int:
        texts = [w.text.lower() for w in words]
        n = len(self.wake)
        for i in range(len(texts) - n, -1, -1):  # the last occurrence: "robot ... robot stop"
            if tuple(texts[i : i + n]) == self.wake:
                return i
        return -1

    def decide(self, transcript: Transcript, now_s: float, *, own_sound: bool = False,
               is_stop: Callable[[str], bool] | None = None) -> GateDecision:
        """``own_sound``: the appliance was sounding during the utterance (see the module
        docstring); ``is_stop``: whether a command text means "stop" (the NLU decides)."""
        words = list(transcript.words)
        armed = self._armed_until_s is not None and now_s <= self._armed_until_s
        at = self._find_wake(words)
        if at < 0 and own_sound:
            spoken = " ".join(w.text.lower() for w in words
                              if w.text.lower() not in self.ignorable)
            if not (armed and spoken and is_stop is not None and is_stop(spoken)):
                return GateDecision(False, (), "own_prompt", False)
        self._armed_until_s = None
        if at < 0:
            if not armed:
                return GateDecision(False, (), "no_wake_word", False)
            after = words
        else:
            wake_words = words[at : at + len(self.wake)]
            if min(w.confidence for w in wake_words) < self.min_confidence:
                return GateDecision(False, (), "low_confidence_wake_word", False)
            after = words[at + len(self.wake) :]
        if any(w.text in self.garbage for w in after):
            # Words after the wake word that are no command ("robot, hello there"): refuse
            # rather than guess from the command-like part.
            return GateDecision(False, (), "unexpected_words", True)
        command = tuple(w for w in after if w.text.lower() not in self.ignorable)
        if not command:
            if at >= 0 and self.window_s > 0 and not any(
                w.text in UNKNOWN_MARKERS for w in after
            ):
                self._armed_until_s = now_s + self.window_s
            return GateDecision(False, (), "wake_word_only", True)
        if min(w.confidence for w in command) < self.min_confidence:
            return GateDecision(False, command, "low_confidence", True)
        return GateDecision(True, command, "", True)
