import pytest

from appliance.settings import ConfigError
from appliance.speech.config import load_speech_config, parse_speech_config


def test_shipped_config_parses():
    cfg = load_speech_config()
    assert cfg.engine == "whisper" and cfg.wake_word == "robot"
    assert cfg.endpoint.hangover_complete_s <= cfg.endpoint.hangover_incomplete_s


def test_defaults_from_empty_table():
    assert parse_speech_config(None).engine == "whisper"


def test_whisper_threads_are_read():
    assert parse_speech_config(None).whisper_threads == 1
    assert parse_speech_config({"whisper_threads": 2}).whisper_threads == 2


def test_raw_min_snr_is_read():
    cfg = parse_speech_config({"denoise": {"raw_min_snr_db": 35}})
    assert cfg.denoise.raw_min_snr_db == 35.0 and cfg.denoise.enabled


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"engine": "kaldi"}, "speech.engine"),
        ({"wake_word": "robot!"}, "speech.wake_word"),
        ({"wake_word": 3}, "speech.wake_word"),
        ({"min_word_confidence": 1.5}, "speech.min_word_confidence"),
        ({"typo_key": 1}, "speech.typo_key"),
        ({"endpoint": {"end_threshold": 0.9, "start_threshold": 0.5}},
         "speech.endpoint.end_threshold"),
        ({"endpoint": {"max_utterance_s": 100}}, "speech.endpoint.max_utterance_s"),
        ({"denoise": {"enabled": "yes"}}, "speech.denoise.enabled"),
        ({"denoise": {"raw_min_snr_db": -3}}, "speech.denoise.raw_min_snr_db"),
        ({"pocketsphinx": {"beam": 2}}, "speech.pocketsphinx.beam"),
        ({"vosk_model": "../x/y"}, "speech.vosk_model"),
        ({"wearer": "../anna"}, "speech.wearer"),
        ({"wearer": "anna smith"}, "speech.wearer"),
        ({"wearer": 7}, "speech.wearer"),
        ({"whisper_threads": 0}, "speech.whisper_threads"),
        ({"whisper_threads": 4}, "speech.whisper_threads"),
        ({"whisper_threads": 1.5}, "speech.whisper_threads"),
    ],
)
def test_bad_values_name_the_key(table, key):
    with pytest.raises(ConfigError) as exc:
        parse_speech_config(table, "exovoice.toml")
    assert exc.value.key == key


def test_relative_paths_resolve_next_to_the_config(tmp_path):
    cfg = parse_speech_config({"intents_path": "my_intents.yaml", "models_dir": "models"},
                              str(tmp_path / "exovoice.toml"))
    assert cfg.intents_path == tmp_path / "my_intents.yaml"
    assert cfg.models_dir == tmp_path / "models"


def test_malformed_intents_file_is_one_line_naming_the_line(tmp_path):
    import subprocess
    import sys

    import numpy as np

    from appliance.speech.capture import write_wav

    (tmp_path / "intents.yaml").write_text("---\ntype: intent\nname: stop\nutterances:\n"
                                           "  - stop\n  - [broken\n")
    (tmp_path / "exovoice.toml").write_text('[speech]\nintents_path = "intents.yaml"\n')
    write_wav(tmp_path / "a.wav", np.zeros(1600, np.int16))
    r = subprocess.run([sys.executable, "-m", "appliance.cli", "transcribe", "--config",
                        str(tmp_path / "exovoice.toml"), str(tmp_path / "a.wav")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "line" in r.stderr


def test_wearer_and_profiles_dir_are_read():
    cfg = parse_speech_config({"wearer": "anna", "profiles_dir": "/srv/w"})
    assert cfg.wearer == "anna" and str(cfg.profiles_dir) == "/srv/w"
    assert parse_speech_config(None).wearer == ""
