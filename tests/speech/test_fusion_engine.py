"""The fusion engine's three rules, with its real parts built and their answers scripted, and
once end to end on a shipped recording."""

from __future__ import annotations

import pytest

from appliance.speech.engine_embedding import Decision
from appliance.speech.recognizer import Transcript, Word


@pytest.fixture(scope="module")
def fusion():
    from appliance.speech.pipeline import SpeechPipeline

    return SpeechPipeline.from_config(engine="fusion")


class ScriptedGrammar:
    def __init__(self, words: tuple[str, ...]) -> None:
        self.words = words

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        return Transcript(tuple(Word(w, 0.9) for w in self.words))


@pytest.mark.parametrize(("grammar", "decision", "expected"), [
    # The model is sure of a command (verified wake word): its phrase wins.
    (("robot", "stand", "up"), Decision("wake:stop", 0.97, ("robot", "stop")), "robot stop"),
    # The model is sure it was no command: PocketSphinx's command is vetoed.
    (("robot", "stand"), Decision("wake_other", 0.8, ("robot", "<other>")), ""),
    (("robot", "walk"), Decision("none", 0.6, ()), ""),
    # Unsure, or a command below its threshold (no words): PocketSphinx's words stand.
    (("robot", "walk"), Decision("wake_other", 0.4, ("robot", "<other>")), "robot walk"),
    (("robot", "walk"), Decision("wake:walk", 0.3, ()), "robot walk"),
    # A command the verifier did not hear the wake word of is not sure enough to win.
    (("robot", "sit"), Decision("wake:stand", 0.99, ("stand",)), "robot sit"),
])
def test_rules(fusion, grammar, decision, expected):
    rec = fusion.recognizer
    saved = rec.grammar, rec.model.decide
    try:
        rec.grammar = ScriptedGrammar(grammar)
        rec.model.decide = lambda: decision
        assert rec.finish().text == expected
        assert rec.last == decision
    finally:
        rec.grammar, rec.model.decide = saved


def test_shipped_stop_recording_is_heard(fusion):
    from pathlib import Path

    import appliance.speech as speech
    from appliance.speech.capture import WavFileSource

    wav = Path(speech.__file__).parent / "data" / "demo" / "06_stop.wav"
    fusion.reset()
    events = list(fusion.process(WavFileSource(wav).frames()))
    assert [e.intent for e in events if e.intent] == ["stop"]
    assert fusion.engine == "fusion"
