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
