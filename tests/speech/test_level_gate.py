"""The level gate's noise floor (appliance.speech.vad)."""

import numpy as np

from appliance.speech.vad import NoiseFloorGate, frame_level_db


def _frames(rms: float, n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.clip(rng.normal(0, rms, 160), -32768, 32767).astype(np.int16) for _ in range(n)]


def test_frame_level_ignores_dc_offset():
    x = _frames(100.0, 1)[0]
    assert abs(frame_level_db(x) - frame_level_db(x + 5000)) < 0.5


def test_floor_is_frozen_inside_an_utterance():
    """A command longer than the floor's window must not become its own floor."""
    tracking, frozen = NoiseFloorGate(window_s=1.0), NoiseFloorGate(window_s=1.0)
    for f in _frames(30.0, 100):
        tracking.score(f, 1.0)
        frozen.score(f, 1.0)
    noise_floor = frozen.floor_db
    speech = _frames(3000.0, 200, seed=1)
    for f in speech:
        tracking.score(f, 1.0)
        frozen.score(f, 1.0, track_floor=False)
    assert abs(frozen.floor_db - noise_floor) < 0.01
    assert tracking.floor_db > noise_floor + 30  # the old behaviour: speech is the floor
    assert frozen.score(speech[-1], 1.0, track_floor=False) == 1.0
    assert tracking.score(speech[-1], 1.0) < 1.0


def test_floor_follows_a_louder_room_between_utterances():
    gate = NoiseFloorGate(window_s=1.0)
    for f in _frames(30.0, 100):
        gate.score(f, 1.0)
    quiet = gate.floor_db
    for f in _frames(300.0, 150, seed=2):
        gate.score(f, 1.0)
    assert gate.floor_db > quiet + 15
