"""Shared fixtures: a real pipeline (PocketSphinx + RNNoise + the shipped NLU) built once,
and TTS audio made with the Debian tools (skipped with a clear reason where they are absent)."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from appliance.speech.capture import read_wav


@pytest.fixture(scope="session")
def pipeline():
    from appliance.speech.pipeline import SpeechPipeline

    return SpeechPipeline.from_config(engine="pocketsphinx")


@pytest.fixture(scope="session")
def tts(tmp_path_factory):
    """tts(text, voice="awb") -> 16 kHz int16 speech with 0.5 s of silence around it."""
    if shutil.which("flite") is None:
        pytest.skip("flite (Debian package) is not installed")
    tmp = tmp_path_factory.mktemp("tts")
    cache: dict[tuple[str, str], np.ndarray] = {}

    def make(text: str, voice: str = "awb") -> np.ndarray:
        key = (text, voice)
        if key not in cache:
            out = tmp / f"{len(cache)}.wav"
            subprocess.run(["flite", "-voice", voice, "-t", text, "-o", str(out)], check=True,
                           capture_output=True)
            x = read_wav(out)
            pad = np.zeros(8000, np.int16)
            cache[key] = np.concatenate([pad, x, pad])
        return cache[key]

    return make


@pytest.fixture(scope="session")
def embedding_pipeline():
    """The embedding engine (pretrained front end + the shipped command model)."""
    from appliance.speech.pipeline import SpeechPipeline

    return SpeechPipeline.from_config(engine="embedding")


@pytest.fixture(scope="session")
def espeak(tmp_path_factory):
    """espeak(text, voice) -> 16 kHz int16 speech with 0.5 s of silence around it, from an
    eSpeak NG voice that training never used (the evaluation set's tune voices)."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng (Debian package) is not installed")
    from appliance.speech.tts import Voice, synthesize

    tmp = tmp_path_factory.mktemp("espeak")

    def make(text: str, voice: str = "en-us+m5") -> np.ndarray:
        x = synthesize(Voice("espeak", voice, 150), text, tmp)
        pad = np.zeros(8000, np.int16)
        return np.concatenate([pad, x, pad])

    return make
