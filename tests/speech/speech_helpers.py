"""Helpers shared by the speech tests (imported by name: tests/ has no packages)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def events_for(pipeline, samples):
    from appliance.speech.capture import split_frames

    pipeline.reset()
    return list(pipeline.process(split_frames(np.asarray(samples, dtype=np.int16))))


DEMO_DIR = Path(__file__).resolve().parents[2] / "appliance" / "speech" / "data" / "demo"
