"""`exovoice demo` (what `make demo` runs) end to end: recordings -> speech -> socket ->
motion loop -> simulated H3, exit status 0 only when every recording was heard as its
command, nothing faulted and the session ended seated."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_demo_runs_the_scripted_session(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "appliance.cli", "demo", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=600)
    out = proc.stdout
    assert proc.returncode == 0, out[-2000:] + proc.stderr[-2000:]
    assert "01_sit.wav: heard 'robot sit down' -> sit: refused (already sitting)" in out
    assert "03_walk.wav" in out and "walk: accepted" in out
    assert "06_stop.wav" in out and "stop: accepted" in out
    for state in ("standing_up", "initiation", "walk", "completion", "sitting_down"):
        assert f"  {state}\n" in out
    assert (tmp_path / "demo.png").stat().st_size > 20_000
    assert (tmp_path / "run.log").stat().st_size > 0
    # What the headset would have played: one confirmation per decision, in order, with the
    # refused first "sit down" told as such, and the sound itself as a WAV of the session.
    import json

    from appliance.speech.capture import read_wav

    prompts = json.loads((tmp_path / "prompts.json").read_text())
    said = [p["outcome"] for p in prompts if not p["dropped"]]
    assert said == ["refused.already_sitting", "accepted.stand", "accepted.walk",
                    "accepted.speed_up", "accepted.slow_down", "accepted.stop",
                    "accepted.sit"], said
    assert "'already sitting'" in out and "headset prompts" in out
    audio = read_wav(tmp_path / "prompts.wav")
    for p in prompts:
        start = int(p["start_s"] * 16000)
        assert abs(audio[start:start + 1600].astype(int)).max() > 1000  # a prompt sounds there
    assert all(p["decision_to_first_sample_ms"] < 500 for p in prompts)
