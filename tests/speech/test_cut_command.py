"""A command cut by a pause longer than the endpointer's hangover ("robot, speed" ... "up"),
as a wearer who speaks slowly says it: the Whisper engine keeps the first words and joins
the next utterance to them, and the wake word gate takes the result only in the window the
first utterance armed. Scripted Whisper texts: the reading is what is tested here; the
recordings are in benchmarks/speech_paused_commands.py."""

from __future__ import annotations

import logging

from appliance.speech.engine_whisper import WhisperRecognizer
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.recognizer import Transcript, Word
from appliance.speech.wake_word import WakeWordGate
from appliance.speech.whisper_model import WhisperResult
from tests.speech.test_whisper_engine import ScriptedModel, _speak


def _engine() -> tuple[WhisperRecognizer, ScriptedModel]:
    vocab = CommandVocabulary.from_intents(
        {"stand": ["stand up"], "stop": ["stop", "stop moving"], "speed_up": ["speed up"],
         "maintain": ["keep moving"]}, "robot")
    model = ScriptedModel(WhisperResult("", "", -0.2, 0.01, (), None))
    return WhisperRecognizer(vocab, model=model), model  # type: ignore[arg-type]


def _say(rec: WhisperRecognizer, model: ScriptedModel, text: str) -> list[str]:
    model.result = WhisperResult(text, "", -0.2, 0.01, (), None)
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words]


def test_the_first_words_arm_the_gate_and_the_rest_completes_the_command(caplog):
    rec, model = _engine()
    gate = WakeWordGate("robot", window_s=3.0, garbage=rec.vocab.garbage)
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        first = _say(rec, model, "Robot, speed.")
    assert first == ["robot"]
    assert any("waiting for the rest" in r.getMessage() for r in caplog.records)
    decision = gate.decide(Transcript(tuple(Word(w, 0.9) for w in first)), 10.0)
    assert decision.reason == "wake_word_only"
    rest = _say(rec, model, "Up.")
    assert rest == ["speed", "up"]
    decision = gate.decide(Transcript(tuple(Word(w, 0.9) for w in rest)), 11.0)
    assert decision.passed and decision.command_text == "speed up"


def test_the_rest_is_taken_once_and_only_after_its_first_words():
    rec, model = _engine()
    assert _say(rec, model, "Robot, keep.") == ["robot"]
    assert _say(rec, model, "Moving.") == ["keep", "moving"]
    assert "keep" not in _say(rec, model, "Moving.")  # nothing is kept after a join
    # Without the first words before it, "Up." stays what it was.
    assert _say(rec, model, "Up.") != ["speed", "up"]


def test_after_the_first_words_only_their_rest_is_heard_without_the_wake_word():
    rec, model = _engine()
    _say(rec, model, "Robot, speed.")
    # Before, "robot, speed" armed nothing, so a command without the wake word after it was
    # refused; the window armed now is for the rest of the command only.
    assert _say(rec, model, "Stand up.") == []
    # Not a stop without the wake word either: the lone "up" of "robot, speed ... up" can
    # be written "Stop.", and a said stop has its wake word.
    _say(rec, model, "Robot, speed.")
    assert _say(rec, model, "Stop.") == []
    _say(rec, model, "Robot, speed.")
    assert _say(rec, model, "Robot, stop.") == ["robot", "stop"]
    _say(rec, model, "Robot, speed.")
    assert _say(rec, model, "Up there.") == []  # more than the rest
    _say(rec, model, "Robot, speed.")
    assert _say(rec, model, "Robot, stand up.") == ["robot", "stand", "up"]  # a new command


def test_no_first_words_from_an_unknown_word_a_whole_command_or_a_reset():
    rec, model = _engine()
    # An unknown word after "keep": no first half of a command, refused as before.
    assert _say(rec, model, "Robot, keep sorry.") != ["robot"]
    assert _say(rec, model, "Moving.") != ["keep", "moving"]
    # A whole command is no first half ("stop" is a command of its own).
    assert _say(rec, model, "Robot, stop.") == ["robot", "stop"]
    # A reset (another recording) forgets the first words.
    _say(rec, model, "Robot, speed.")
    rec.reset()
    assert _say(rec, model, "Up.") != ["speed", "up"]
