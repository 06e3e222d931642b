from appliance.speech.recognizer import Transcript, Word
from appliance.speech.wake_word import WakeWordGate


def tr(*words, conf=0.9):
    return Transcript(tuple(Word(w, conf) for w in words))


def test_command_after_wake_word_passes_stripped():
    d = WakeWordGate("robot").decide(tr("robot", "please", "stop", "now"), 0.0)
    assert d.passed and d.command_text == "stop"


def test_no_wake_word_never_passes():
    gate = WakeWordGate("robot")
    for words in (("stop",), ("slow", "down"), ("hello",), ()):
        d = gate.decide(tr(*words), 0.0)
        assert not d.passed and d.reason == "no_wake_word"


def test_wake_word_must_come_before_the_command():
    assert not WakeWordGate("robot").decide(tr("stop", "robot"), 0.0).passed


def test_configurable_multiword_wake_word():
    gate = WakeWordGate("hey exo")
    assert gate.decide(tr("hey", "exo", "sit", "down"), 0.0).command_text == "sit down"
    assert not gate.decide(tr("robot", "sit", "down"), 0.0).passed


def test_low_confidence_is_refused():
    gate = WakeWordGate("robot", min_confidence=0.5)
    words = Transcript((Word("robot", 0.95), Word("walk", 0.2)))
    d = gate.decide(words, 0.0)
    assert not d.passed and d.reason == "low_confidence"
    d = gate.decide(Transcript((Word("robot", 0.3), Word("walk", 0.99))), 0.0)
    assert not d.passed and d.reason == "low_confidence_wake_word"


def test_wake_word_alone_arms_the_next_utterance_once():
    gate = WakeWordGate("robot", window_s=3.0)
    assert gate.decide(tr("robot"), 10.0).reason == "wake_word_only"
    assert gate.decide(tr("stop"), 12.0).passed
    assert not gate.decide(tr("stop"), 12.5).passed  # used up


def test_armed_window_expires():
    gate = WakeWordGate("robot", window_s=3.0)
    gate.decide(tr("robot"), 10.0)
    assert not gate.decide(tr("stop"), 13.5).passed


def test_garbage_after_wake_word_refuses():
    gate = WakeWordGate("robot", garbage=("hello", "me", "by"))
    d = gate.decide(tr("robot", "stand", "by", "me"), 0.0)
    assert not d.passed and d.reason == "unexpected_words"


def test_vosk_unknown_markers_are_dropped():
    d = WakeWordGate("robot").decide(tr("[unk]", "robot", "[unk]", "sit"), 0.0)
    assert d.passed and d.command_text == "sit"
