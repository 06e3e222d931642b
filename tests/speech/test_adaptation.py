"""The wearer fit: deterministic, never below the generic thresholds, refuses unknown classes;
takes trimmed as the endpointer would hand them over."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.speech.adaptation import (
    PREROLL_S,
    TAIL_S,
    fit_wearer_model,
    take_variants,
    trim_take,
)
from appliance.speech.command_model import FEATURE_DIM, load_command_model
from appliance.speech.training.anchor_bank import AnchorBank, load_anchor_bank


@pytest.fixture(scope="module")
def generic():
    return load_command_model()


@pytest.fixture(scope="module")
def small_bank():
    """Every 10th clip of the shipped bank: the same classes and voices, a tenth of the time."""
    bank = load_anchor_bank()
    keep = np.arange(0, len(bank.labels), 10)
    return AnchorBank(bank.features[keep], tuple(bank.labels[i] for i in keep),
                      bank.voices[keep])


def _wearer(generic, seed=0):
    """A 'wearer' whose takes are bank-like features shifted by a fixed offset (a voice)."""
    rng = np.random.default_rng(seed)
    offset = rng.normal(0, 0.5, FEATURE_DIM).astype(np.float32) * generic.scale
    labels = [f"wake:{i}" for i in generic.intents for _ in range(3)] + ["none"] * 4
    x = generic.mean + offset + rng.normal(0, 1, (len(labels), FEATURE_DIM)) * generic.scale
    return x.astype(np.float32), labels


def test_fit_is_deterministic_and_keeps_thresholds_at_or_above_generic(generic, small_bank):
    x, labels = _wearer(generic)
    a = fit_wearer_model(generic, small_bank, x, labels, wearer="anna").model
    b = fit_wearer_model(generic, small_bank, x, labels, wearer="anna").model
    for (wa, ba), (wb, bb) in zip(a.layers + a.wake_layers, b.layers + b.wake_layers,
                                  strict=True):
        assert np.array_equal(wa, wb) and np.array_equal(ba, bb)
    assert all(a.thresholds[i] >= generic.thresholds[i] for i in generic.intents)
    assert a.wake_threshold >= generic.wake_threshold
    assert a.classes == generic.classes and a.info["training"]["adapted_for"] == "anna"
    # It learnt the wearer: its own takes are heard as what they were labelled.
    p = a.probabilities(x)
    assert np.mean([a.classes[k] == lab for k, lab in zip(p.argmax(1), labels, strict=True)]) \
        > 0.9


def test_takes_of_an_unknown_class_are_refused(generic, small_bank):
    x, _ = _wearer(generic)
    with pytest.raises(ValueError, match="unknown classes"):
        fit_wearer_model(generic, small_bank, x[:1], ["wake:dance"])


def test_trim_keeps_the_endpointers_margins_and_variants_differ():
    rng = np.random.default_rng(0)
    speech = (rng.normal(0, 3000, 16000)).astype(np.int16)
    x = np.concatenate([np.zeros(32000, np.int16), speech, np.zeros(32000, np.int16)])
    t = trim_take(x)
    expected = 16000 + int(PREROLL_S * 16000) + int(TAIL_S * 16000)
    assert abs(len(t) - expected) <= 160
    background = rng.normal(0, 30, 160000).astype(np.int16)
    variants = take_variants(x, background, np.random.default_rng(1))
    assert len(variants) == 7 and np.array_equal(variants[0], t)
    assert len({len(v) for v in variants}) >= 3  # the slower and faster copies
    assert all(v.dtype == np.int16 for v in variants)
