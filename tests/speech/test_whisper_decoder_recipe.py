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



def _utterances(seed: int = 1, extras=None):
    from appliance.speech.training.whisper_decoder import Extras

    intents = {k: list(v) for k, v in load_dataset(default_dataset_path()).intents.items()}
    return voice_utterances(data.TRAIN_VOICES[0], intents, random.Random(seed),
                            extras or Extras())


def test_the_extras_come_last_and_leave_the_shipped_recipes_sentences_as_they_were():
    from appliance.speech.training.whisper_decoder import Extras

    extras = Extras(names=5, motor_bare=3, motor_wake=2)
    shipped, utts = _utterances(), _utterances(extras=extras)
    assert [u.text for u in utts[: len(shipped)]] == [u.text for u in shipped]
    added = utts[len(shipped):]
    assert [u.label.split(":")[0] for u in added] == (
        ["name"] * 5 + ["motor_bare"] * 3 + ["motor_wake"] * 2)
    assert not any(u.label.startswith(("name:", "motor_")) for u in shipped)
    # what Whisper is to write after a name or over the motors is what was said
    assert all(not u.text.lower().startswith("robot") for u in added[:8])
    assert all("robot" in u.text.lower() for u in added[8:])


@pytest.mark.parametrize("kwargs", [{"names": -1}, {"motor_wake": -2},
                                    {"motor_snr_min_db": 25.0}, {"motor_snr_min_db": -40.0}])
def test_extras_out_of_range_are_refused(kwargs):
    from appliance.speech.training.whisper_decoder import Extras

    with pytest.raises(ValueError):
        Extras(**kwargs)


def test_no_command_without_the_wake_word_of_the_near_miss_benchmark_is_said_after_a_name():
    from appliance.speech.evaluation.evalset import COMMANDS_WITHOUT_WAKE
    from appliance.speech.training.whisper_decoder import without_wake_sentences

    sentences = without_wake_sentences()
    for text in COMMANDS_WITHOUT_WAKE:
        assert in_evaluation(text, sentences), text
    assert in_evaluation("Robert sit down now", sentences)  # such a clip is dropped
    assert not in_evaluation("Rodney, let's walk", sentences)
    # the shipped recipe's clips are dropped by the evaluation's own sentences alone
    assert not in_evaluation("can you stand up now", evaluation_sentences([]))


def test_the_training_motors_are_never_the_walking_benchmarks_and_are_drawn_from_the_seed():
    from appliance.speech.training.whisper_decoder import motor_clip

    speech = (3000 * np.sin(np.arange(16000) / 7.0)).astype(np.int16)
    seen = set()
    for seed in range(12):
        clip, drawn = motor_clip(speech, np.random.default_rng(seed), snr_min_db=5.0)
        again, _ = motor_clip(speech, np.random.default_rng(seed), snr_min_db=5.0)
        assert np.array_equal(clip, again)
        assert clip.dtype == np.float32 and 0 < np.abs(clip).max() <= 1.0
        assert len(clip) > len(speech)  # motor sound before and after the speech
        assert 5.0 <= drawn["snr_db"] <= 20.0
        # the benchmark's motor: gear ratio 100, 4 pole pairs, 60 teeth, 0 or 2 speed-ups
        assert drawn["gear_ratio"] != 100.0 and drawn["pole_pairs"] != 4
        assert drawn["mesh_teeth"] != 60 and drawn["speed_ups"] not in (0, 2)
        seen.add(drawn["gear_ratio"])
    assert len(seen) > 1
