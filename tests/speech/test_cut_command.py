"""A command cut by a pause longer than the endpointer's hangover ("robot, speed" ... "up"),
as a wearer who speaks slowly says it: the Whisper engine keeps the first utterance's audio,
hears the next one joined to it, and the wake word gate takes the result only in the window
the first utterance armed. Scripted Whisper texts (the reading is what is tested) and one
real recording pair through the whole pipeline."""

from __future__ import annotations

import logging

import numpy as np

from appliance.speech.engine_whisper import WhisperRecognizer
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.recognizer import Transcript, Word
from appliance.speech.wake_word import WakeWordGate
from appliance.speech.whisper_model import WhisperResult
from tests.speech.test_whisper_engine import ScriptedModel, _speak

ONE_UTTERANCE = 70 * 160  # the samples ``_speak`` feeds


class JoiningModel(ScriptedModel):
    """``result`` for one utterance, ``joined`` for audio as long as two."""

    joined = WhisperResult("", "", 0.0, 1.0)

    def transcribe(self, audio, prefix, max_tokens=0, skip_words=frozenset(), rivals=None):
        one = super().transcribe(audio, prefix, max_tokens, skip_words, rivals)
        return self.joined if audio.size > ONE_UTTERANCE else one


def _engine() -> tuple[WhisperRecognizer, JoiningModel]:
    vocab = CommandVocabulary.from_intents(
        {"stand": ["stand up"], "stop": ["stop", "stop moving"], "speed_up": ["speed up"],
         "maintain": ["keep moving"]}, "robot")
    model = JoiningModel(WhisperResult("", "", -0.2, 0.01, (), None))
    return WhisperRecognizer(vocab, model=model), model  # type: ignore[arg-type]


def _say(rec: WhisperRecognizer, model: JoiningModel, text: str, joined: str = "") -> list[str]:
    model.result = WhisperResult(text, "", -0.2, 0.01, (), None)
    model.joined = WhisperResult(joined, "", -0.2, 0.01, (), None)
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words]


def _decide(gate: WakeWordGate, words: list[str], now_s: float) -> tuple[bool, str]:
    d = gate.decide(Transcript(tuple(Word(w, 0.9) for w in words)), now_s)
    return d.passed, d.reason or d.command_text


def test_the_first_words_arm_the_gate_and_the_two_heard_as_one_give_the_command(caplog):
    rec, model = _engine()
    gate = WakeWordGate("robot", window_s=3.0, garbage=rec.vocab.garbage)
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        first = _say(rec, model, "Robot, speed.")
        assert first == ["robot"]
        assert _decide(gate, first, 10.0) == (False, "wake_word_only")
        # The lone "up" written as the prompt's pattern, its wake word copied: the two
        # utterances heard as one say what was meant.
        rest = _say(rec, model, "Up.", joined="Robot, speed up.")
    assert rest == ["speed", "up"]  # without the wake word: the gate's window decides
    assert _decide(gate, rest, 11.0) == (True, "speed up")
    assert any("the two heard as one" in r.getMessage() and "taken in the window" in
               r.getMessage() for r in caplog.records)
    # Later than the window: the gate refuses it.
    _say(rec, model, "Robot, speed.")
    _decide(gate, ["robot"], 20.0)
    late = _say(rec, model, "Up.", joined="Robot, speed up.")
    assert _decide(gate, late, 24.0) == (False, "no_wake_word")


def test_after_the_first_words_only_their_rest_is_heard_without_the_wake_word():
    rec, model = _engine()
    # Before, "robot, speed" armed nothing, so a command without the wake word after it was
    # refused; the window armed now is for the rest of the command only, not even a stop:
    # the lone "up" of "robot, speed ... up" can be written "Stop.".
    for text, joined in (("Stand up.", "Robot, speed, stand up."), ("Stop.", "Robot, stop."),
                         ("Up.", "Robot, speed."), ("Up there.", "Robot, speed up there.")):
        assert _say(rec, model, "Robot, speed.") == ["robot"]
        assert _say(rec, model, text, joined=joined) == [], text
    # A new command with the wake word is heard as ever.
    _say(rec, model, "Robot, speed.")
    assert _say(rec, model, "Robot, stand up.", joined="Robot, speed up.") == \
        ["robot", "stand", "up"]
    # Taken once: nothing is kept after a join.
    _say(rec, model, "Robot, keep.")
    assert _say(rec, model, "Moving.", joined="Robot, keep moving.") == ["keep", "moving"]
    assert "keep" not in _say(rec, model, "Moving.", joined="Robot, keep moving.")


def test_no_first_words_from_an_unknown_word_a_whole_command_or_a_reset():
    rec, model = _engine()
    # An unknown word after "keep": no first half of a command, refused as before.
    assert _say(rec, model, "Robot, keep sorry.") != ["robot"]
    assert _say(rec, model, "Moving.", joined="Robot, keep moving.") != ["keep", "moving"]
    # A whole command is no first half ("stop" is a command of its own).
    assert _say(rec, model, "Robot, stop.") == ["robot", "stop"]
    assert _say(rec, model, "Moving.", joined="Robot, stop moving.") != ["stop", "moving"]
    # A reset (another recording) forgets the first words.
    _say(rec, model, "Robot, speed.")
    rec.reset()
    assert _say(rec, model, "Up.", joined="Robot, speed up.") != ["speed", "up"]


def test_a_recorded_command_cut_by_a_pause_through_the_pipeline(espeak):
    """A tune voice's "robot, speed" and "up" 0.8 s apart: speed up; "robot, speed" and
    "stand up": nothing (each alone is no command, and the second is not the rest)."""
    from appliance.speech.capture import split_frames
    from appliance.speech.pipeline import SpeechPipeline

    pipeline = SpeechPipeline.from_config(engine="whisper", wearer="")
    gap = np.zeros(int(0.8 * 16000), np.int16)

    def fired(first: str, second: str) -> list[str]:
        pipeline.reset()
        audio = np.concatenate([espeak(first)[:-8000], gap, espeak(second)[8000:]])
        return [e.intent for e in pipeline.process(split_frames(audio)) if e.intent]

    assert fired("robot, speed", "up") == ["speed_up"]
    assert fired("robot, keep", "moving") == ["maintain"]
    assert fired("robot, speed", "stand up") == []


def test_a_joined_hearing_whose_pause_was_written_as_a_sentence_end_is_read_whole():
    # The fitted decoder's "Robot... speed. Up.": the first sentence alone is the first
    # words again; the whole text is the command. A copy after it is not the rest.
    rec, model = _engine()
    assert _say(rec, model, "Robot, speed.") == ["robot"]
    model.result = WhisperResult("Up.", "", -0.2, 0.01, (), None)
    model.joined = WhisperResult("Robot... speed.", "Robot... speed. Up.", -0.2, 0.01, (), None)
    _speak(rec, 50, 20)
    assert [w.text for w in rec.finish().words] == ["speed", "up"]
    assert _say(rec, model, "Robot, speed.") == ["robot"]
    model.result = WhisperResult("Up.", "", -0.2, 0.01, (), None)
    model.joined = WhisperResult("Robot... speed.", "Robot... speed. Robot, stop.", -0.2, 0.01,
                                 (), None)
    _speak(rec, 50, 20)
    assert rec.finish().words == ()
