"""Helpers shared by the speech tests (imported by name: tests/ has no packages)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def events_for(pipeline, samples):
    from appliance.speech.capture import split_frames

    pipeline.reset()
    return list(pipeline.process(split_frames(np.asarray(samples, dtype=np.int16))))


DEMO_DIR = Path(__file__).resolve().parents[2] / "appliance" / "speech" / "data" / "demo"

#: The shipped recordings and the intent each says ("robot sit down", ...).
DEMO_INTENTS = {
    "01_sit.wav": "sit", "02_stand.wav": "stand", "03_walk.wav": "walk",
    "04_speed_up.wav": "speed_up", "05_slow_down.wav": "slow_down", "06_stop.wav": "stop",
}
