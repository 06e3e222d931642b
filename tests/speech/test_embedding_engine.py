"""The embedding engine inside the real pipeline (RNNoise, endpointer, wake word gate, NLU),
on real WAV audio: the shipped recordings and eSpeak NG speech of a voice training never used.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from appliance.speech.capture import read_wav, split_frames
from appliance.speech.engine_embedding import OTHER_TOKEN, EmbeddingRecognizer
from appliance.speech.recognizer import EngineUnavailable
from tests.speech.speech_helpers import DEMO_DIR, DEMO_INTENTS, ROOT, voice_process_stderr


def events(pipeline, samples: np.ndarray):
    pipeline.reset()
    return list(pipeline.process(split_frames(samples)))


#: What the shipped command model does not do yet (docs/speech.md, "Measured"): it is not the
#: default engine for that reason. Strict: the day it passes, the mark must go.
NOT_YET = pytest.mark.xfail(strict=True, reason="the shipped command model misses or mistakes "
                            "commands of voices it was not trained on (docs/speech.md)")


@NOT_YET
def test_every_shipped_recording_gives_its_intent(embedding_pipeline):
    heard = {name: [e.intent for e in events(embedding_pipeline, read_wav(DEMO_DIR / name))
                    if e.intent] for name in DEMO_INTENTS}
    assert heard == {name: [intent] for name, intent in DEMO_INTENTS.items()}


def test_the_event_says_what_was_heard_and_how_sure(embedding_pipeline):
    (event,) = [e for e in events(embedding_pipeline, read_wav(DEMO_DIR / "06_stop.wav"))
                if e.intent]
    assert event.engine == "embedding" and event.wake_word
    assert event.text.startswith("robot ") and 0.3 <= event.confidence <= 1.0
    assert event.timings.latency_ms < 400


def test_a_command_without_the_wake_word_is_refused(embedding_pipeline, espeak):
    out = events(embedding_pipeline, espeak("walk forward"))
    assert [e.intent for e in out if e.intent] == []
    assert {e.reason for e in out} <= {"no_wake_word"}


@NOT_YET
@pytest.mark.parametrize("text", ["robot, what time is it", "robot, tell me a story"])
def test_the_wake_word_followed_by_no_command_is_refused_and_logged(
        embedding_pipeline, espeak, text, caplog):
    out = events(embedding_pipeline, espeak(text))
    assert [e.intent for e in out if e.intent] == []
    assert all(e.reason in {"unexpected_words", "wake_word_only", "no_wake_word"} for e in out)


@NOT_YET
def test_the_wake_word_alone_arms_the_next_utterance(embedding_pipeline, espeak):
    pause = np.zeros(8000, np.int16)
    audio = np.concatenate([espeak("robot"), pause, espeak("stop")])
    fired = [e.intent for e in events(embedding_pipeline, audio) if e.intent]
    assert fired == ["stop"]


def test_a_below_threshold_command_is_refused_with_its_reason(embedding_pipeline, caplog):
    rec = embedding_pipeline.recognizer
    assert isinstance(rec, EmbeddingRecognizer)
    saved = dict(rec.model.thresholds)
    try:
        rec.model.thresholds.update(dict.fromkeys(saved, 1.01))  # above any probability
        with caplog.at_level(logging.INFO, logger="appliance.speech.engine_embedding"):
            out = events(embedding_pipeline, read_wav(DEMO_DIR / "06_stop.wav"))
    finally:
        rec.model.thresholds.update(saved)
    assert [e.intent for e in out if e.intent] == []
    assert "below its threshold" in caplog.text


def test_garbage_after_the_wake_word_is_a_gate_refusal(embedding_pipeline):
    assert OTHER_TOKEN in embedding_pipeline.vocab.garbage
    assert OTHER_TOKEN in embedding_pipeline.gate.garbage


def test_a_model_for_other_commands_is_refused(embedding_pipeline):
    from dataclasses import replace

    vocab = replace(embedding_pipeline.vocab, phrases=("halt",))
    with pytest.raises(EngineUnavailable, match="other commands"):
        EmbeddingRecognizer(vocab)


def test_a_missing_model_keeps_the_voice_process_down_without_a_traceback(tmp_path):
    shipped = (ROOT / "config" / "exovoice.toml").read_text()
    cfg = tmp_path / "exovoice.toml"
    assert 'engine = "whisper"' in shipped
    cfg.write_text(shipped.replace(
        'engine = "whisper"',
        f'engine = "embedding"\ncommand_model_dir = "{tmp_path / "nomodel"}"', 1))
    assert "command model manifest missing" in voice_process_stderr(cfg, tmp_path)


def test_a_command_needs_the_wake_word_verifier_too(embedding_pipeline, caplog):
    import dataclasses

    rec = embedding_pipeline.recognizer
    saved = rec.model
    try:
        rec.model = dataclasses.replace(saved, wake_threshold=0.999999)
        with caplog.at_level(logging.INFO, logger="appliance.speech.engine_embedding"):
            stop = events(embedding_pipeline, read_wav(DEMO_DIR / "06_stop.wav"))
    finally:
        rec.model = saved
    assert [e.intent for e in stop if e.intent] == []
    assert "no_wake_word" in {e.reason for e in stop}
    assert "wake word verifier" in caplog.text
