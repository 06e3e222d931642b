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

    return SpeechPipeline.from_config()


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
