"""Training-data generation and training, end to end on a tiny scale (one eSpeak NG voice):
the same chain ``make train-speech`` runs, so a change that breaks it fails here, not an
hour into a retraining."""

from __future__ import annotations

import dataclasses
import random
import shutil

import numpy as np
import pytest

from appliance.speech.command_model import NONE, WAKE_OTHER, CommandModel, load_command_model
from appliance.speech.evaluation import evalset
from appliance.speech.nlu import default_dataset_path, load_dataset
from appliance.speech.training import augment
from appliance.speech.training.__main__ import (
    canonical_phrases,
    choose_thresholds,
    choose_wake_threshold,
    fit,
    fit_wake_verifier,
)
from appliance.speech.training.corpus import EVERYDAY, sample_utterances
from appliance.speech.training.data import TRAIN_VOICES, build_features
from appliance.speech.tts import SynthesizerMissing, Voice, check_installed, is_reserved

INTENTS = {k: list(v) for k, v in load_dataset(default_dataset_path()).intents.items()}


def test_reserved_acceptance_voices_cannot_be_made():
    for engine, name in (("espeak", "en-gb-scotland"), ("espeak", "en-029+f2"),
                         ("espeak", "en-us+f3"), ("espeak", "en-gb-scotland+m3"),
                         ("piper", "en_US-joe-medium")):
        assert is_reserved(engine, name)
    with pytest.raises(ValueError, match="reserved"):
        Voice("espeak", "en-029")
    assert not is_reserved("espeak", "en-us+f4")


def test_no_training_or_evaluation_voice_is_reserved_and_the_splits_are_disjoint():
    train = {(v.engine, v.name) for v in TRAIN_VOICES}
    tune = {(v.engine, v.name) for v in evalset.TUNE_VOICES}
    held = {(v.engine, v.name) for v in evalset.HELDOUT_VOICES}
    assert not (train & tune) and not (train & held) and not (tune & held)
    assert not any(is_reserved(e, n) for e, n in train | tune | held)
    # Whole synthesizers held out: none of the held-out split's synthesizers is trained on.
    assert not {e for e, _ in held} & {e for e, _ in train | tune}


def test_training_sentences_share_nothing_with_the_evaluation_distractors():
    def core(text: str) -> str:
        return text.lower().replace("robot,", "").replace("robot", "").strip(" ,.")

    evaluation = {core(t) for t in (*evalset.DISTRACTORS, *evalset.NEAR_MISSES)}
    assert not evaluation & {core(t) for t in EVERYDAY}


def test_the_other_phrasings_are_the_files_phrases_that_no_eval_file_or_bank_take_says():
    from appliance.speech.enrollment import enrollment_script

    def core(text: str) -> str:
        return text.lower().replace("okay robot,", "").replace("robot,", "").strip(" ,.")

    intents = load_dataset(default_dataset_path()).intents
    said = {core(p) for p in evalset.PAPER_PHRASES} | {core(t) for t, _ in evalset.VARIANTS}
    said |= {core(s.text) for s in enrollment_script(3) if s.kind == "command"}
    assert len(evalset.OTHER_PHRASINGS) == 3 * len(intents)
    for text, intent in evalset.OTHER_PHRASINGS:
        assert core(text) in intents[intent] and core(text) not in said, text


def test_a_missing_synthesizer_says_what_to_install(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(SynthesizerMissing, match="apt-get install rhvoice"):
        check_installed({"rhvoice"})


def test_the_corpus_is_drawn_deterministically_with_every_kind():
    a = sample_utterances(INTENTS, "robot", random.Random(3), n_wake_per_intent=2,
                          n_bare_per_intent=1, n_wake_only=1, n_wake_other=3, n_none=3)
    b = sample_utterances(INTENTS, "robot", random.Random(3), n_wake_per_intent=2,
                          n_bare_per_intent=1, n_wake_only=1, n_wake_other=3, n_none=3)
    assert a == b
    labels = {u.label for u in a}
    assert {NONE, WAKE_OTHER, "wake_only", "wake:walk", "bare:stop"} <= labels
    assert all(u.text.startswith(("robot", "okay robot", "hey robot")) for u in a
               if u.label.startswith("wake"))
    assert all("robot" not in u.text for u in a if u.label.startswith("bare:"))


def test_augmentation_sets_the_snr_and_the_pauses():
    rng = np.random.default_rng(0)
    speech = (np.sin(np.arange(16000) / 5.0) * 8000).astype(np.int16)
    aug = augment.Augmentation("coloured", 5.0, 0.0, -6.0, 0.2, 0.3)
    clip = augment.apply(speech, aug, rng, None)
    assert len(clip) == 16000 + int(0.2 * 16000) + int(0.3 * 16000)
    assert abs(20 * np.log10(np.abs(clip).max() / 32767) + 6.0) < 0.1
    noise = clip[: int(0.2 * 16000)].astype(float)
    body = clip[3200:19200].astype(float)
    snr = 10 * np.log10(np.mean(body**2) / np.mean(noise**2) - 1)
    assert 3.0 < snr < 7.0
    with pytest.raises(ValueError, match="babble"):
        augment.apply(speech, augment.Augmentation("babble", 5, 0, -6, 0.1, 0.1), rng, None)


@pytest.mark.slow
def test_generation_training_thresholds_and_export_round_trip(tmp_path):
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed")
    per_voice = {"n_wake_per_intent": 2, "n_bare_per_intent": 1, "n_wake_only": 2,
                 "n_wake_other": 4, "n_none": 4}
    voices = [Voice("espeak", "en-us+m1"), Voice("espeak", "en-gb+f2")]
    x, labels, records = build_features(voices, INTENTS, "robot", 5, processes=1,
                                        per_voice=per_voice, copies=1, log=lambda _m: None)
    again, _labels2, _ = build_features(voices[:1], INTENTS, "robot", 5, processes=1,
                                       per_voice=per_voice, copies=1, log=lambda _m: None)
    np.testing.assert_array_equal(x[: len(again)], again)  # same seed, same features
    assert len(records) == len(labels) == len(x) and records[0]["voice"] == "en-us+m1"
    classes = sorted(set(labels) | {"wake_only"})
    mean, scale, layers = fit(x, labels, classes, seed=5)
    model = CommandModel(tuple(classes), canonical_phrases(INTENTS),
                         dict.fromkeys(sorted(INTENTS), 0.5), mean, scale, layers,
                         {"training": {"wake_word": "robot"}}, *fit_wake_verifier(x, labels, 5))
    model = dataclasses.replace(model, wake_threshold=choose_wake_threshold(model, x, labels))
    thresholds, _report = choose_thresholds(model, x, labels)
    assert set(thresholds) == set(INTENTS) and all(0.3 <= t <= 0.99 for t in
                                                   thresholds.values())
    model = dataclasses.replace(model, thresholds=thresholds)
    model.save(tmp_path)
    loaded = load_command_model(tmp_path)
    np.testing.assert_allclose(loaded.probabilities(x[:5]), model.probabilities(x[:5]),
                               rtol=1e-5)
    np.testing.assert_allclose(loaded.wake_probability(x[:5]), model.wake_probability(x[:5]),
                               rtol=1e-5)
