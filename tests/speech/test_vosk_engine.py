"""Everything around the Vosk model that can be checked without one (none ships here)."""

import pytest

from appliance.speech.engine_vosk import resolve_vosk_model, transcript_from_vosk
from appliance.speech.recognizer import EngineUnavailable
from appliance.speech.wake_word import WakeWordGate


def test_result_json_with_word_confidences():
    result = {"result": [{"word": "robot", "conf": 0.97, "start": 0.1, "end": 0.5},
                         {"word": "[unk]", "conf": 0.6, "start": 0.5, "end": 0.7},
                         {"word": "stop", "conf": 0.88, "start": 0.7, "end": 1.0}],
              "text": "robot [unk] stop"}
    t = transcript_from_vosk(result)
    assert t.text == "robot [unk] stop" and t.words[2].confidence == 0.88
    d = WakeWordGate("robot").decide(t, 0.0)
    assert d.passed and d.command_text == "stop"


def test_unk_only_never_passes():
    t = transcript_from_vosk({"result": [{"word": "[unk]", "conf": 1.0}], "text": "[unk]"})
    assert not WakeWordGate("robot").decide(t, 0.0).passed


def test_missing_model_message_names_the_install_command(tmp_path):
    with pytest.raises(EngineUnavailable, match="exovoice models install PATH_OR_URL"):
        resolve_vosk_model(tmp_path, "vosk-model-small-en-us-0.15")


def test_installed_model_folder_is_found(tmp_path):
    (tmp_path / "vosk-model-small-en-us-0.15" / "am").mkdir(parents=True)
    assert resolve_vosk_model(tmp_path, "vosk-model-small-en-us-0.15").name.startswith("vosk")


def test_broken_model_folder_is_one_line_error(tmp_path):
    from appliance.speech.engine_vosk import VoskRecognizer
    from appliance.speech.grammar import CommandVocabulary

    model = tmp_path / "m"
    (model / "am").mkdir(parents=True)
    vocab = CommandVocabulary.from_intents({"stop": ["stop"]}, "robot")
    with pytest.raises(EngineUnavailable, match="cannot load Vosk model"):
        VoskRecognizer(vocab, model)
