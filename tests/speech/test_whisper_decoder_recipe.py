"""The decoder fine-tuning recipe (training/whisper_decoder.py) without PyTorch: what it trains
on, and the model helpers it reads. The fit itself needs PyTorch and is not part of make test."""

from __future__ import annotations

import random

import numpy as np
import pytest

from appliance.speech.evaluation.evalset import MORE_NEAR_MISSES, NEAR_MISSES
from appliance.speech.nlu import default_dataset_path, load_dataset
from appliance.speech.training import data
from appliance.speech.training.whisper_decoder import (
    WAKE_NEAR,
    evaluation_sentences,
    in_evaluation,
    voice_utterances,
    written,
)


@pytest.mark.parametrize(("text", "out"), [
    ("robot, stand up", "Robot, stand up."),
    ("hey robot keep moving", "Hey robot keep moving."),
    ("robot?", "Robot?"),
])
def test_targets_are_written_as_whisper_writes_a_sentence(text, out):
    assert written(text) == out


def test_every_near_miss_of_the_benchmarks_is_recognised_as_an_evaluation_sentence():
    sentences = evaluation_sentences([])
    for text in (*NEAR_MISSES, *MORE_NEAR_MISSES):
        assert in_evaluation(text, sentences), text
    # other leads and plurals are the same sentence; a training-only one is not
    assert in_evaluation("okay robot, call my daughters", sentences)
    assert not in_evaluation("robot, sit tight for a moment", sentences)
    assert not in_evaluation("robot, keep walking", sentences)


def test_no_training_only_near_miss_is_a_sentence_of_the_evaluation():
    sentences = evaluation_sentences([])
    said = [s for s in WAKE_NEAR if in_evaluation(s, sentences)]
    # "keep the change" is the one overlap with an NLU benchmark list, not a speech list
    assert said == []


def test_a_voice_says_as_many_non_commands_as_commands_with_the_wake_word():
    intents = {k: list(v) for k, v in load_dataset(default_dataset_path()).intents.items()}
    utts = voice_utterances(data.TRAIN_VOICES[0], intents, random.Random(1))
    wake = sum(u.label.startswith("wake:") for u in utts)
    other = sum(not u.label.startswith("wake:") for u in utts)
    assert wake > 0 and other >= wake
    # the same seed, the same sentences
    again = voice_utterances(data.TRAIN_VOICES[0], intents, random.Random(1))
    assert [u.text for u in utts] == [u.text for u in again]


def test_the_window_the_decoder_attends_to_covers_the_padded_audio():
    from appliance.speech.whisper_model import WhisperModel

    model = WhisperModel()
    audio = np.zeros(16000, np.float32)  # 1 s: padded to the 6 s window
    window, states = model.encode_window(audio)
    assert window.shape == (300, 384)
    assert states.shape == (50, 384)
    assert np.array_equal(window[:50], states)
    ids = model.text_tokens("Robot, stop.")
    assert ids and model.special_token("<|endoftext|>") not in ids
