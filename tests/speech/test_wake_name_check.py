"""The wake word name check: its window, its files, its place in the whisper engine, and the
shipped check on real synthetic speech of voices it was never trained on."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

import appliance.speech.wake_name_check as wnc
from appliance.speech.engine_whisper import WhisperRecognizer
from appliance.speech.recognizer import EngineUnavailable
from appliance.speech.wake_name_check import (
    LEAD_S,
    PAD_S,
    WINDOW_S,
    WakeNameCheck,
    WakeNameCheckError,
    load_wake_name_check,
    onset_window,
)
from appliance.speech.whisper_model import WhisperResult
from tests.speech.test_whisper_engine import ScriptedModel, _speak, _vocab

RATE = 16000


def test_the_window_starts_a_little_before_the_speech_after_its_padding():
    x = np.zeros(3 * RATE, np.int16)
    x[RATE : RATE + 4000] = 6000  # speech from 1.0 s
    x[: RATE // 2] = 30  # a quiet hiss before it is not the onset
    w = onset_window(x)
    assert len(w) == round((PAD_S + WINDOW_S) * RATE)
    first = int(np.flatnonzero(w == 6000)[0])
    assert first == round((PAD_S + LEAD_S) * RATE)
    assert not np.any(w[: round(PAD_S * RATE)])


def test_a_short_or_empty_utterance_is_padded_not_refused():
    assert not np.any(onset_window(np.zeros(0, np.int16)))
    w = onset_window(np.full(800, 5000, np.int16))
    assert len(w) == round((PAD_S + WINDOW_S) * RATE) and np.count_nonzero(w) == 800


def test_the_shipped_check_loads_and_names_its_training():
    check = load_wake_name_check()
    assert 0.0 < check.threshold < 1.0
    training = check.info["training"]
    from appliance.speech.evalset import HELDOUT_VOICES, TUNE_VOICES

    trained = set(training["voices"])
    assert not trained & {f"{v.engine}:{v.name}" for v in (*TUNE_VOICES, *HELDOUT_VOICES)}
    # the benchmark's held-out names are in no training sentence
    assert not {"Roberta", "nobody", "Nobody"} & set(training["names"])


def _copy(tmp_path: Path) -> Path:
    d = tmp_path / "check"
    shutil.copytree(wnc.SHIPPED_DIR, d)
    return d


@pytest.mark.parametrize("damage", ["weights", "sha", "version", "window", "missing"])
def test_damaged_files_are_one_clear_error(tmp_path, damage):
    d = _copy(tmp_path)
    meta_path = d / wnc.MANIFEST_NAME
    meta = json.loads(meta_path.read_text())
    if damage == "weights":
        data = bytearray((d / wnc.WEIGHTS_NAME).read_bytes())
        data[len(data) // 2] ^= 0xFF
        (d / wnc.WEIGHTS_NAME).write_bytes(bytes(data))
    elif damage == "missing":
        (d / wnc.WEIGHTS_NAME).unlink()
    else:
        if damage == "sha":
            meta["weights_sha256"] = "0" * 64
        elif damage == "version":
            meta["format_version"] = 99
        else:
            meta["window"]["window_s"] = 2.0
        meta_path.write_text(json.dumps(meta))
    with pytest.raises(WakeNameCheckError, match="wake word name check"):
        load_wake_name_check(d)


def test_a_damaged_check_keeps_the_voice_process_down(monkeypatch, tmp_path):
    from appliance.speech.pipeline import SpeechPipeline

    d = _copy(tmp_path)
    (d / wnc.MANIFEST_NAME).write_text("{not json")
    monkeypatch.setattr(wnc, "SHIPPED_DIR", d)
    with pytest.raises(EngineUnavailable, match="whisper_name_check = false"):
        SpeechPipeline.from_config(engine="whisper")


class FixedCheck(WakeNameCheck):
    """The check's decision where a test needs a given one (the engine's use is tested)."""

    def __init__(self, p_wake: float) -> None:
        super().__init__(np.zeros(1), np.ones(1), (), 0.5)
        object.__setattr__(self, "p_wake", p_wake)
        object.__setattr__(self, "calls", [])

    def probability(self, features):
        self.calls.append(features)  # type: ignore[attr-defined]
        return self.p_wake  # type: ignore[attr-defined]


def _heard(text: str, p_wake: float) -> tuple[list[str], FixedCheck]:
    check = FixedCheck(p_wake)
    rec = WhisperRecognizer(_vocab(), model=ScriptedModel(WhisperResult(text, "", -0.1, 0.0)),
                            name_check=check)  # type: ignore[arg-type]
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words], check


def test_a_command_whose_start_sounds_like_a_name_is_read_without_the_wake_word(caplog):
    with caplog.at_level(logging.INFO):
        words, check = _heard("Robot, stand up.", 0.1)
    assert words == ["stand", "up"]  # the gate refuses it unless a said "robot" armed it
    assert len(check.calls) == 1
    assert "sounds like a name or another word" in caplog.text
    words, _ = _heard("Robot, stand up.", 0.9)
    assert words == ["robot", "stand", "up"]


@pytest.mark.parametrize(("text", "words"), [
    ("Robot, stop.", ["robot", "stop"]),  # stop is never doubted: a false one ends in a hold
    ("Okay, robot, stand up.", ["okay", "robot", "stand", "up"]),  # not where it listens
    ("Robot, what time is it?", ["robot"] + ["<other>"] * 4),  # no command: nothing to doubt
])
def test_the_check_is_asked_only_before_a_motion_from_a_text_that_begins_with_it(text, words):
    heard, check = _heard(text, 0.0)
    assert heard == words and check.calls == []


def test_the_shipped_check_tells_the_wake_word_from_a_name_on_a_voice_it_never_heard(espeak):
    from appliance.speech.speech_embedding import shared_models
    from appliance.speech.wake_name_check import window_features

    check = load_wake_name_check()
    models = shared_models()

    def p(text: str) -> float:
        return float(check.probability(window_features(models, espeak(text))))

    for said in ("robot, walk forward", "robot, sit down", "robot, stand up"):
        assert p(said) >= check.threshold, said
    for named in ("Rob, walk forward", "Robert, sit down", "walk forward"):
        assert p(named) < check.threshold, named
