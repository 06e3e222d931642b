"""The shipped command model, its format checks, and the pooled features it reads.

A model file that is missing, corrupt or of another version must be a one-line error at
start (the voice process stays down, the motion process holds), never a traceback and never
a model that silently gives other answers."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from appliance.speech.command_model import (
    FEATURE_DIM,
    MANIFEST_NAME,
    NONE,
    SHIPPED_MODEL_DIR,
    WAKE_ONLY,
    WAKE_OTHER,
    WEIGHTS_NAME,
    CommandModelError,
    load_command_model,
    pool_features,
)
from appliance.speech.training.__main__ import MOTION_MIN_THRESHOLD


@pytest.fixture()
def model_copy(tmp_path: Path) -> Path:
    d = tmp_path / "model"
    shutil.copytree(SHIPPED_MODEL_DIR, d)
    return d


def test_the_shipped_model_loads_with_its_checksums_and_manifest():
    m = load_command_model()
    assert {NONE, WAKE_ONLY, WAKE_OTHER} <= set(m.classes)
    assert set(m.intents) == {"maintain", "stand", "sit", "stop", "walk", "slow_down",
                              "speed_up"}
    info = m.info["training"]
    assert len(info["voices"]) >= 40 and info["manifest_sha256"]
    assert (SHIPPED_MODEL_DIR / info["manifest"]).is_file()
    p = m.probabilities(np.zeros(FEATURE_DIM, np.float32))
    assert p.shape == (len(m.classes),) and abs(float(p.sum()) - 1.0) < 1e-5
    assert 0.0 <= m.wake_probability(np.zeros(FEATURE_DIM, np.float32)) <= 1.0
    assert 0.5 <= m.wake_threshold < 1.0


def test_commands_that_start_a_motion_need_at_least_the_confidence_of_stop():
    m = load_command_model()
    for intent, t in m.thresholds.items():
        if intent != "stop":
            assert t >= MOTION_MIN_THRESHOLD
            assert t >= m.thresholds["stop"]


def test_corrupt_weights_are_refused(model_copy):
    w = model_copy / WEIGHTS_NAME
    data = bytearray(w.read_bytes())
    data[len(data) // 2] ^= 0x55
    w.write_bytes(bytes(data))
    with pytest.raises(CommandModelError, match="sha256"):
        load_command_model(model_copy)


@pytest.mark.parametrize("change, message", [
    (lambda m: m.update(format_version=99), "format version 99"),
    (lambda m: m["front_end"].update(embedding_model_sha256="0" * 64), "another front end"),
    (lambda m: m.pop("thresholds"), "malformed"),
    (lambda m: m["thresholds"].update(walk=0.0), "thresholds outside"),
    (lambda m: m["classes"].pop(), "inconsistent"),
    (lambda m: m.update(wake_threshold=1.5), "wake threshold"),
    (lambda m: m.update(n_wake_layers=0), "wake word verifier"),
])
def test_a_manifest_of_another_version_or_shape_is_refused(model_copy, change, message):
    path = model_copy / MANIFEST_NAME
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))
    with pytest.raises(CommandModelError, match=message):
        load_command_model(model_copy)


def test_missing_or_unreadable_files_name_the_file(tmp_path, model_copy):
    with pytest.raises(CommandModelError, match=r"manifest missing.*make train-speech"):
        load_command_model(tmp_path)
    (model_copy / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(CommandModelError, match=MANIFEST_NAME):
        load_command_model(model_copy)


def test_weights_of_the_wrong_shape_are_refused_even_with_a_matching_checksum(model_copy):
    m = load_command_model(model_copy)
    w0, b0 = m.layers[0]
    broken = dataclasses.replace(m, layers=((w0[:-1], b0), *m.layers[1:]))
    broken.save(model_copy)
    with pytest.raises(CommandModelError, match="layer 0 shape"):
        load_command_model(model_copy)


def test_the_wake_verifier_reads_only_the_start_of_the_utterance():
    m = load_command_model()
    rng = np.random.default_rng(1)
    f = rng.standard_normal(FEATURE_DIM).astype(np.float32)
    g = f.copy()
    g[96:-1] = rng.standard_normal(FEATURE_DIM - 97)  # other words after the start
    assert m.wake_probability(f) == m.wake_probability(g)


def test_pooled_features_keep_order_and_length():
    rng = np.random.default_rng(0)
    e = rng.standard_normal((12, 96)).astype(np.float32)
    f = pool_features(e)
    assert f.shape == (FEATURE_DIM,)
    assert not np.allclose(f, pool_features(e[::-1]))  # "robot stop" is not "stop robot"
    assert np.allclose(pool_features(e[:1])[:96], e[0])
    assert np.all(pool_features(np.zeros((0, 96))) == 0)
    with pytest.raises(ValueError):
        pool_features(np.zeros((3, 95)))
