"""The wake word name check: its reading of the alignment and the states, its files, its place
in the whisper engine, and the shipped check on real Whisper states of a voice it was never
trained on."""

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
    HALF_FRAMES,
    N_SEGMENTS,
    SEGMENT_FRAMES,
    STATE_DIM,
    WakeNameCheck,
    WakeNameCheckError,
    first_word_frames,
    junction_features,
    load_wake_name_check,
)
from appliance.speech.whisper_model import WhisperResult, weights_sha256
from tests.speech.test_whisper_engine import ScriptedModel, _speak, _vocab


@pytest.mark.parametrize(("tokens", "frames", "first"), [
    ([" Robot", ",", " walk"], [24, 3, 10], ("robot", 24)),
    ([" Rob", "ot", ",", " stop"], [10, 12, 2, 9], ("robot", 22)),  # a word of two tokens
    ([" Robot", " stand"], [30, 8], ("robot", 30)),
    ([",", " Robot"], [2, 20], ("robot", 20)),  # only letters count, as in the engine
    ([], [], None),
    ([" Robot"], [], None),  # not measured
])
def test_the_first_word_and_where_it_ends(tokens, frames, first):
    assert first_word_frames([(t, 0.5) for t in tokens], frames) == first


def test_the_engine_reads_the_first_word_of_an_alignment_the_same_way():
    rec = WhisperRecognizer(_vocab(), model=ScriptedModel(WhisperResult("", "", 0.0, 0.0)))  # type: ignore[arg-type]
    result = WhisperResult("Robot, stand up.", "", -0.1, 0.0,
                           ((" Rob", 0.5), ("ot", 0.5), (",", 0.4), (" stand", 0.6)),
                           None, (10, 12, 2, 9))
    word, frames, _ = rec._aligned_words(result)[0]
    assert first_word_frames(result.unprompted, result.unprompted_frames) == (word, frames)


def test_the_window_is_the_states_either_side_of_the_end_in_order():
    states = np.repeat(np.arange(100, dtype=np.float32)[:, None], STATE_DIM, axis=1)
    f = junction_features(states, 50).reshape(N_SEGMENTS, STATE_DIM)
    first = np.arange(50 - HALF_FRAMES, 50 - HALF_FRAMES + SEGMENT_FRAMES).mean()
    assert f[0, 0] == pytest.approx(first) and np.all(np.diff(f[:, 0]) == SEGMENT_FRAMES)
    # near the start of the audio and past its end: zeros, not a shifted window
    early = junction_features(states[:40], 5).reshape(N_SEGMENTS, STATE_DIM)
    assert np.all(early[0] == 0) and early[2, 0] == pytest.approx(np.arange(0, 5).sum() / 10)
    with pytest.raises(ValueError):
        junction_features(np.zeros((10, 3)), 5)


def test_the_shipped_check_loads_for_the_installed_weights_and_names_its_training():
    check = load_wake_name_check(weights_sha256())
    assert 0.0 < check.threshold < 1.0
    training = check.info["training"]
    from appliance.speech.evaluation.evalset import HELDOUT_VOICES, TUNE_VOICES

    trained = set(training["voices"])
    assert not trained & {f"{v.engine}:{v.name}" for v in (*TUNE_VOICES, *HELDOUT_VOICES)}
    # the benchmark's names that training never heard
    assert not {"Roberta", "nobody", "Nobody"} & set(training["names"])


def _copy(tmp_path: Path) -> Path:
    d = tmp_path / "check"
    shutil.copytree(wnc.SHIPPED_DIR, d)
    return d


@pytest.mark.parametrize("damage", ["weights", "sha", "version", "window", "missing",
                                    "other weights"])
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
        elif damage == "window":
            meta["window"]["half_frames"] = 50
        else:
            meta["whisper_weights_sha256"] = "1" * 64
        meta_path.write_text(json.dumps(meta))
    with pytest.raises(WakeNameCheckError, match="wake word name check"):
        load_wake_name_check(weights_sha256(), d)


def test_a_damaged_check_keeps_the_voice_process_down(monkeypatch, tmp_path):
    from appliance.speech.pipeline import SpeechPipeline

    d = _copy(tmp_path)
    (d / wnc.MANIFEST_NAME).write_text("{not json")
    monkeypatch.setattr(wnc, "SHIPPED_DIR", d)
    with pytest.raises(EngineUnavailable, match="whisper_name_check = false"):
        SpeechPipeline.from_config(engine="whisper")


def test_a_check_for_other_whisper_weights_is_left_out_and_logged(caplog):
    from appliance.speech.config import load_speech_config
    from appliance.speech.pipeline import _load_name_check
    from appliance.speech.whisper_model import float_model_dir

    cfg = load_speech_config(None).replace(whisper_model_dir=float_model_dir())
    with caplog.at_level(logging.WARNING):
        assert _load_name_check(cfg) is None  # the shipped check reads the int8 copy's states
    assert "other Whisper weights" in caplog.text and "runs without it" in caplog.text
    assert _load_name_check(load_speech_config(None)) is not None


class FixedCheck(WakeNameCheck):
    """The check's decision where a test needs a given one (the engine's use is tested)."""

    def __init__(self, p_wake: float, weights: str = "scripted") -> None:
        super().__init__(np.zeros(1), np.ones(1), (), 0.5, weights)
        object.__setattr__(self, "p_wake", p_wake)
        object.__setattr__(self, "calls", [])

    def probability(self, features):
        self.calls.append(features)  # type: ignore[attr-defined]
        return self.p_wake  # type: ignore[attr-defined]


def _result(text: str, aligned: bool = True) -> WhisperResult:
    words = text.replace(",", " ,").replace(".", " .").split()
    tokens = tuple((t if t in ",." else " " + t, 0.5) for t in words)
    return WhisperResult(text, "", -0.1, 0.0, tokens if aligned else (),
                         np.ones((120, STATE_DIM), np.float32),
                         tuple(24 if i == 0 else 8 for i in range(len(tokens))) if aligned
                         else ())


def _heard(result: WhisperResult, p_wake: float) -> tuple[list[str], FixedCheck]:
    check = FixedCheck(p_wake)
    model = ScriptedModel(result)
    model.weights_sha256 = "scripted"  # type: ignore[attr-defined]
    rec = WhisperRecognizer(_vocab(), model=model, name_check=check)  # type: ignore[arg-type]
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words], check


def test_a_command_whose_wake_word_sounds_like_a_name_is_read_without_it(caplog):
    with caplog.at_level(logging.INFO):
        words, check = _heard(_result("Robot, stand up."), 0.01)
    assert words == ["stand", "up"]  # the gate refuses it unless a said "robot" armed it
    assert len(check.calls) == 1 and check.calls[0].shape == (N_SEGMENTS * STATE_DIM,)
    assert "sounds like a name or another word" in caplog.text
    words, _ = _heard(_result("Robot, stand up."), 0.9)
    assert words == ["robot", "stand", "up"]


@pytest.mark.parametrize(("result", "words"), [
    (_result("Robot, stop."), ["robot", "stop"]),  # never doubted: a false stop holds
    (_result("Look, robot, stand up."), ["<other>", "robot", "stand", "up"]),  # not at the start
    (_result("Robot, what time is it?"), ["robot"] + ["<other>"] * 4),  # no command
    (_result("Robot, stand up.", aligned=False), ["robot", "stand", "up"]),  # not measured
])
def test_the_check_is_asked_only_before_a_motion_from_a_text_that_begins_with_it(result, words):
    heard, check = _heard(result, 0.0)
    assert heard == words and check.calls == []


@pytest.mark.parametrize("text", ["Okay robot, stand up.", "Hey robot, stand up."])
def test_a_wake_word_after_a_filler_or_a_lead_in_is_checked_too(text):
    # "Hey robot, stand up." was the fitted decoder's text for a bystander's "hello, stand up"
    words, check = _heard(_result(text), 0.01)
    assert "robot" not in words and len(check.calls) == 1
    words, _ = _heard(_result(text), 0.9)
    assert words[-3:] == ["robot", "stand", "up"]


def test_a_check_for_other_whisper_weights_is_refused_at_start():
    model = ScriptedModel(_result("Robot, stand up."))
    model.weights_sha256 = "these"  # type: ignore[attr-defined]
    with pytest.raises(EngineUnavailable, match="other Whisper weights"):
        WhisperRecognizer(_vocab(), model=model,  # type: ignore[arg-type]
                          name_check=FixedCheck(0.9, "those"))


def test_the_shipped_check_tells_the_wake_word_from_a_name_on_a_voice_it_never_heard(
        espeak):
    from appliance.speech.training.wake_names import clip_features
    from appliance.speech.whisper_model import WhisperModel

    check = load_wake_name_check(weights_sha256())
    model = WhisperModel()

    def p(said: str, written: str) -> float:
        return float(check.probability(clip_features(model, espeak(said), written)))

    for said, written in (("robot, walk forward", "Robot, walk forward."),
                          ("robot, sit down", "Robot, sit down.")):
        assert p(said, written) >= check.threshold, said
    for said, written in (("Rob, walk forward", "Robot, walk forward."),
                          ("Robert, sit down", "Robot, sit down.")):
        assert p(said, written) < check.threshold, said
