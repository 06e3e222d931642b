"""Per-utterance level normalisation in front of the recogniser (``recognizer_level_db``).

The recogniser is wrapped by a spy that records every frame it is fed, so the tests check the
audio the decoder actually hears, on the real pipeline (RNNoise, PocketSphinx, the NLU).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from speech_helpers import DEMO_DIR, events_for

from appliance.settings import ConfigError
from appliance.speech.capture import read_wav
from appliance.speech.config import load_speech_config, parse_speech_config
from appliance.speech.pipeline import SpeechPipeline
from appliance.speech.vad import frame_level_db


class FedFrames:
    """Wraps a recogniser; keeps what it is fed."""

    def __init__(self, inner) -> None:  # type: ignore[no-untyped-def]
        self.inner = inner
        self.engine = inner.engine
        self.frames: list[np.ndarray] = []

    def reset(self) -> None:
        self.frames = []
        self.inner.reset()

    def start(self) -> None:
        self.inner.start()

    def feed(self, frame: np.ndarray) -> None:
        self.frames.append(np.array(frame, copy=True))
        self.inner.feed(frame)

    def partial(self) -> list[str]:
        return self.inner.partial()

    def finish(self, trailing_pause_s: float = 0.0):  # type: ignore[no-untyped-def]
        return self.inner.finish(trailing_pause_s)


def spied(pipeline: SpeechPipeline, **changes: float) -> tuple[SpeechPipeline, FedFrames]:
    spy = FedFrames(pipeline.recognizer)
    cfg = dataclasses.replace(pipeline.config, **changes)
    return SpeechPipeline(cfg, spy, pipeline.vocab, pipeline.intent_parser), spy


def scaled(name: str, gain_db: float) -> np.ndarray:
    x = read_wav(DEMO_DIR / name).astype(np.float64) * 10 ** (gain_db / 20)
    return np.clip(np.rint(x), -32768, 32767).astype(np.int16)


def peak_db(frames: list[np.ndarray]) -> float:
    return max(frame_level_db(f) for f in frames)


@pytest.mark.parametrize("name,intent", [("06_stop.wav", "stop"), ("03_walk.wav", "walk"),
                                         ("02_stand.wav", "stand")])
def test_a_quiet_microphone_is_heard_at_the_reference_level(pipeline, name, intent):
    target = pipeline.config.recognizer_level_db
    tol = pipeline.config.recognizer_level_tolerance_db
    p, spy = spied(pipeline)
    quiet = scaled(name, -30.0)
    events = events_for(p, quiet)
    assert [e.intent for e in events if e.intent] == [intent]
    assert peak_db(list(quiet[: quiet.size // 160 * 160].reshape(-1, 160))) < target - 25
    assert abs(peak_db(spy.frames) - target) <= tol + 0.5  # ...and not to the decoder


def test_switched_off_or_in_range_the_audio_is_passed_unchanged(pipeline):
    x = scaled("06_stop.wav", -3.0)  # the recording peaks 4.9 dB above the reference
    inputs = {x[i:i + 160].tobytes() for i in range(0, x.size - 159, 160)}
    for changes in ({"recognizer_level_db": 0.0}, {}):
        p, spy = spied(pipeline, **changes)
        events = events_for(p, x)
        assert events[-1].intent == "stop"
        assert spy.frames and all(f.tobytes() in inputs for f in spy.frames), \
            "the decoder hears the microphone's frames bit for bit"
    loud = read_wav(DEMO_DIR / "06_stop.wav")  # 4.9 dB over the reference: brought down
    loud_inputs = {loud[i:i + 160].tobytes() for i in range(0, loud.size - 159, 160)}
    p, spy = spied(pipeline)
    events_for(p, loud)
    assert not any(f.tobytes() in loud_inputs for f in spy.frames if np.any(f))
    assert abs(peak_db(spy.frames) - pipeline.config.recognizer_level_db) < 0.5


def test_the_gain_is_limited(pipeline):
    p, spy = spied(pipeline, recognizer_max_gain_db=10.0)
    events_for(p, scaled("06_stop.wav", -30.0))
    target = pipeline.config.recognizer_level_db
    assert peak_db(spy.frames) < target - 15  # 30 dB too quiet, at most 10 dB made up


def test_amplification_never_pushes_a_later_louder_frame_over_the_reference(pipeline):
    """The noise-step case: an utterance opened by a step into quiet noise gets a large gain
    from its first 0.5 s, and the command after it arrives at full level: from that frame
    on the gain is cut, so the command is not amplified into clipping."""
    p, spy = spied(pipeline)
    p.reset()
    cfg = pipeline.config
    p._stream = 1  # the raw row
    rng = np.random.default_rng(5)
    quiet = rng.normal(0, 30, 160).astype(np.int16)  # ~30 dB
    loud = rng.normal(0, 3000, 160).astype(np.int16)  # ~70 dB
    p._gain_db = 25.0
    p._feed(np.stack((quiet, quiet)))
    assert frame_level_db(spy.frames[-1]) == pytest.approx(frame_level_db(quiet) + 25, abs=0.5)
    for _ in range(3):
        p._feed(np.stack((loud, loud)))
        assert frame_level_db(spy.frames[-1]) <= (cfg.recognizer_level_db
                                                  + cfg.recognizer_level_tolerance_db)
    assert 0.0 <= p._gain_db < 25.0
    p._gain_db = -6.0  # attenuation is left alone
    p._feed(np.stack((loud, loud)))
    assert frame_level_db(spy.frames[-1]) == pytest.approx(frame_level_db(loud) - 6, abs=0.5)


def test_level_settings_are_validated():
    base = load_speech_config()
    assert base.recognizer_level_db > 0
    with pytest.raises(ConfigError, match="recognizer_max_gain_db"):
        parse_speech_config({"recognizer_max_gain_db": 90}, "test.toml")
    with pytest.raises(ConfigError, match="recognizer_level_db"):
        parse_speech_config({"recognizer_level_db": "loud"}, "test.toml")
