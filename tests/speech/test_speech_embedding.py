"""The pretrained front end: features must not depend on how audio is chunked (training
computes them offline, the appliance while the wearer speaks), and wrong model files are
refused rather than silently giving other features."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from appliance.speech.capture import read_wav
from appliance.speech.speech_embedding import (
    EMBEDDING_DIM,
    FrontEndFiles,
    FrontEndModels,
    FrontEndUnavailable,
    StreamingEmbedder,
    embed_audio,
    shared_models,
    shipped_files,
)
from tests.speech.speech_helpers import DEMO_DIR


@pytest.fixture(scope="module")
def speech() -> np.ndarray:
    return read_wav(DEMO_DIR / "06_stop.wav")


def test_chunking_does_not_change_the_embeddings(speech):
    whole = embed_audio(shared_models(), speech)
    assert whole.shape[1] == EMBEDDING_DIM and len(whole) >= len(speech) // 1280 - 10
    for chunk in (160, 333, 1280, 4001):
        s = StreamingEmbedder(shared_models())
        for i in range(0, len(speech), chunk):
            s.push(speech[i : i + chunk])
        np.testing.assert_array_equal(s.embeddings, whole)


def test_reset_gives_the_same_features_again(speech):
    s = StreamingEmbedder(shared_models())
    s.push(speech)
    first = s.embeddings.copy()
    s.reset()
    assert len(s.embeddings) == 0
    s.push(speech)
    np.testing.assert_array_equal(s.embeddings, first)


def test_silence_is_finite_and_audio_beyond_the_cap_is_ignored():
    s = StreamingEmbedder(shared_models(), max_seconds=2.0)
    s.push(np.zeros(16000 * 5, np.int16))
    assert s.samples_seen == 32000
    # 25 steps of 80 ms; the 10th fills the first 76-frame window
    assert np.all(np.isfinite(s.embeddings)) and len(s.embeddings) == 16


def test_a_changed_model_file_is_refused(tmp_path):
    files = shipped_files()
    mel = tmp_path / "melspectrogram.onnx"
    shutil.copy(files.mel, mel)
    data = bytearray(mel.read_bytes())
    data[-10] ^= 0xFF
    mel.write_bytes(bytes(data))
    with pytest.raises(FrontEndUnavailable, match="sha256"):
        FrontEndModels(FrontEndFiles(mel, files.embedding))
    with pytest.raises(FrontEndUnavailable, match="missing"):
        FrontEndModels(FrontEndFiles(tmp_path / "absent.onnx", files.embedding))
