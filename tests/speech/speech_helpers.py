"""Helpers shared by the speech tests (imported by name: tests/ has no packages)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np


def events_for(pipeline, samples):
    from appliance.speech.capture import split_frames

    pipeline.reset()
    return list(pipeline.process(split_frames(np.asarray(samples, dtype=np.int16))))


ROOT = Path(__file__).resolve().parents[2]
DEMO_DIR = ROOT / "appliance" / "speech" / "data" / "demo"


def voice_process_stderr(config: Path, tmp_path: Path) -> str:
    """Start the real voice process with ``config`` on a shipped recording; it must stay down
    (non-zero exit) without a traceback. Returns its stderr for the caller's message check."""
    r = subprocess.run([sys.executable, "-m", "appliance.cli", "voice", "--config", str(config),
                        "--socket", str(tmp_path / "s.sock"), "--wav",
                        str(DEMO_DIR / "06_stop.wav")],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    return r.stderr

#: The shipped recordings and the intent each says ("robot sit down", ...).
DEMO_INTENTS = {
    "01_sit.wav": "sit", "02_stand.wav": "stand", "03_walk.wav": "walk",
    "04_speed_up.wav": "speed_up", "05_slow_down.wav": "slow_down", "06_stop.wav": "stop",
}
