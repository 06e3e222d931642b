"""Other voices' takes as the generic whisper engine's second opinion: the shipped bank, the
refusals of a damaged one, and the engine's rules (only with the wake word, stricter over a
text Whisper was sure of, after a profile's takes)."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from appliance.speech import voice_bank
from appliance.speech.engine_whisper import WhisperRecognizer
from appliance.speech.evaluation.evalset import HELDOUT_VOICES, TUNE_VOICES
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.recognizer import EngineUnavailable
from appliance.speech.training.data import TRAIN_VOICES
from appliance.speech.voice_bank import VoiceBankUnavailable, load_voice_bank
from appliance.speech.wearer_templates import WearerTemplates, pool_frames
from appliance.speech.whisper_model import WhisperResult, weights_sha256
from tests.speech.test_wearer_templates import SHA, TemplatedModel, _heard, _seq, _templates
from tests.speech.test_whisper_engine import _vocab

INTENTS = ["maintain", "stand", "sit", "stop", "walk", "slow_down", "speed_up"]


def test_the_shipped_bank_is_pinned_and_made_of_training_voices_only():
    """Neither a tune voice (thresholds are chosen there) nor a held-out one (figures are
    reported there) may be in the bank, or those figures would be a profile's."""
    bank = load_voice_bank(weights_sha256(), INTENTS)
    assert bank is not None and bank.frame_step == voice_bank.FRAME_STEP
    assert set(bank.labels) == {*INTENTS, "none"} and len(bank.labels) >= 200
    manifest = json.loads((voice_bank.BANK_DIR / voice_bank.MANIFEST_FILE).read_text())
    assert manifest["sha256"] == voice_bank.BANK_SHA256
    made_of = {m["voice"] for m in manifest["voices"]}
    assert made_of == {f"{v.engine}:{v.name}" for v in voice_bank.VOICES}
    train = {f"{v.engine}:{v.name}" for v in TRAIN_VOICES}
    evaluated = {f"{v.engine}:{v.name}" for v in (*TUNE_VOICES, *HELDOUT_VOICES)}
    assert made_of <= train and not made_of & evaluated


def _copy(tmp_path: Path) -> Path:
    folder = tmp_path / "bank"
    shutil.copytree(voice_bank.BANK_DIR, folder)
    return folder


def test_a_missing_or_altered_bank_is_one_clear_error(tmp_path):
    folder = _copy(tmp_path)
    data = bytearray((folder / voice_bank.BANK_FILE).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (folder / voice_bank.BANK_FILE).write_bytes(bytes(data))
    with pytest.raises(VoiceBankUnavailable, match="does not match its sha256"):
        load_voice_bank(weights_sha256(), INTENTS, folder)
    (folder / voice_bank.BANK_FILE).unlink()
    with pytest.raises(VoiceBankUnavailable, match=r"missing .*make voice-bank"):
        load_voice_bank(weights_sha256(), INTENTS, folder)


def test_a_damaged_bank_keeps_the_pipeline_from_starting(tmp_path, monkeypatch):
    """As for damaged Whisper weights: the voice process does not start without it (and
    the motion process holds); switching the bank off is a config choice, not a fallback."""
    from appliance.speech.pipeline import SpeechPipeline

    folder = _copy(tmp_path)
    (folder / voice_bank.BANK_FILE).write_bytes(b"not the bank")
    monkeypatch.setattr(voice_bank, "BANK_DIR", folder)
    with pytest.raises(EngineUnavailable, match=r"voice bank .* does not match its sha256"):
        SpeechPipeline.from_config(engine="whisper", wearer="")
    config = tmp_path / "exovoice.toml"
    config.write_text("[speech]\nwhisper_voice_bank = false\n")
    pipe = SpeechPipeline.from_config(config, wearer="")
    assert pipe.recognizer.voice_bank is None  # type: ignore[attr-defined]


def test_a_bank_of_other_weights_is_left_out_and_logged(caplog):
    with caplog.at_level(logging.WARNING, logger="appliance.speech.voice_bank"):
        assert load_voice_bank("1" * 64, INTENTS) is None
    assert any("other Whisper weights" in r.getMessage() for r in caplog.records)


def test_a_pooled_bank_matches_a_query_at_its_own_frame_rate():
    seqs = [_seq(10, 60), _seq(20, 60), _seq(30, 60)]
    pooled = WearerTemplates([pool_frames(s, 2) for s in seqs], ["stand", "stop", "none"],
                             ["robot, stand up", "robot, stop", "robot, hello"], SHA, 2)
    m = pooled.match(seqs[0] + 0.01)  # a 20 ms query: pooled before matching
    assert m is not None and m.intent == "stand" and m.distance < 0.01


def _bank_engine(text: str, logprob: float, encoded: np.ndarray | None,
                 templates: WearerTemplates | None = None) -> WhisperRecognizer:
    model = TemplatedModel(WhisperResult(text, "", logprob, 0.01, (), encoded))
    return WhisperRecognizer(_vocab(), model=model, templates=templates,  # type: ignore[arg-type]
                             voice_bank=_templates())


def _between_the_rules() -> np.ndarray:
    """An utterance between the bank's stand take and its negative, near enough to the
    negative that the unsure rule takes it as stand and the sure rule does not."""
    bank = _templates()
    for a in np.linspace(0.0, 1.0, 201):
        q = ((1 - a) * _seq(10) + a * _seq(30)).astype(np.float32)
        m = bank.match(q)
        if (m is not None and m.intent == "stand" and m.accepted_by(voice_bank.RULE)
                and not m.accepted_by(voice_bank.SURE_RULE)):
            return q
    raise AssertionError("no utterance between the two rules")


def test_the_bank_speaks_only_after_the_wake_word_and_more_strictly_over_a_sure_text(caplog):
    near_stand = _seq(10) + 0.01
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        assert _heard(_bank_engine("Robot, sand op.", -1.4, near_stand)) == \
            ["robot", "stand", "up"]
    assert any("another voice's take" in r.getMessage() and "taken as stand" in r.getMessage()
               for r in caplog.records)
    # No wake word in what Whisper wrote (or nothing written): nothing may fire.
    assert _heard(_bank_engine("Sand op.", -1.4, near_stand)) == []
    assert _heard(_bank_engine("", 0.0, near_stand)) == []
    # Sure of a text that is no command: only a take far clearer than any negative speaks.
    assert _heard(_bank_engine("Robot, sandwich.", -0.2, near_stand)) == ["robot", "stand", "up"]
    between = _between_the_rules()
    assert _heard(_bank_engine("Robot, sand op.", -1.4, between)) == ["robot", "stand", "up"]
    assert _heard(_bank_engine("Robot, sandwich.", -0.2, between))[:1] == ["robot"]
    assert "stand" not in _heard(_bank_engine("Robot, sandwich.", -0.2, between))
    # A command Whisper heard stands.
    assert _heard(_bank_engine("Robot, stop.", -0.2, near_stand)) == ["robot", "stop"]


def test_the_wearers_takes_speak_first_and_the_bank_for_the_rest(caplog):
    """With both loaded, a match to the wearer's own takes wins; only an utterance the
    wearer's takes left alone reaches the bank."""
    wearer = WearerTemplates([_seq(50), _seq(60), _seq(70)], ["sit", "walk", "none"],
                             ["robot, sit down", "robot, walk", "robot, hello"], SHA)
    near_wearers_sit = _seq(50) + 0.01
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        assert _heard(_bank_engine("Robot, sand op.", -1.4, near_wearers_sit,
                                   templates=wearer)) == ["robot", "sit", "down"]
    assert any("the wearer's take" in r.getMessage() for r in caplog.records)
    # Far from the wearer's takes, near the bank's stand: the bank speaks.
    assert _heard(_bank_engine("Robot, sand op.", -1.4, _seq(10) + 0.01,
                               templates=wearer)) == ["robot", "stand", "up"]
    # Far from both: nothing is guessed.
    assert _heard(_bank_engine("Robot, sand op.", -1.4, _seq(99), templates=wearer)) == []


def test_a_take_that_contradicts_the_texts_own_command_word_gives_nothing(caplog):
    """"Robot, keep." nearest a take of "robot, sit" once seated a wearer who said "robot,
    keep ... moving": a word that names one command ("sit" here) outweighs a take of another
    command. A stop is still taken: it holds."""
    vocab = CommandVocabulary.from_intents(
        {"stand": ["stand up", "get up"], "stop": ["stop moving", "stop"],
         "sit": ["sit", "sit down"]}, "robot")
    assert vocab.naming_words() == {"sit": "sit", "stop": "stop"}

    def engine(text: str, encoded: np.ndarray) -> WhisperRecognizer:
        # Unsure (-0.7), not too unsure to be read (-0.9): its words are heard.
        model = TemplatedModel(WhisperResult(text, "", -0.7, 0.01, (), encoded))
        return WhisperRecognizer(vocab, model=model,  # type: ignore[arg-type]
                                 voice_bank=_templates())

    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        heard = _heard(engine("Robot, sit sand op.", _seq(10) + 0.01))
    assert "stand" not in heard and "up" not in heard
    assert any("'sit' name another command: nothing" in r.getMessage()
               for r in caplog.records)
    # The same take under a text whose words name nothing: taken.
    assert _heard(engine("Robot, sand op.", _seq(10) + 0.01)) == ["robot", "stand", "up"]
    # A take of stop is taken over any word.
    assert _heard(engine("Robot, sit sand op.", _seq(20) + 0.01)) == ["robot", "stop"]
