"""``exovoice sim-exo`` / ``sim-fault`` as processes: exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "appliance.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def test_sim_exo_runs_for_a_duration_and_reports_its_state(tmp_path: Path) -> None:
    r = run("sim-exo", "--interface", "virtual", "--channel", "cli-test", "--posture", "stand",
            "--duration", "0.3", "--control", str(tmp_path / "c.sock"))
    assert r.returncode == 0, r.stderr
    state = json.loads(r.stdout.strip().splitlines()[-1])
    assert state["angle_deg"] == [0.0] * 6
    assert state["comm_mode"] == 0 and state["bursts_sent"] == 0, "silent until commanded"
    assert not (tmp_path / "c.sock").exists(), "control socket removed on exit"


def test_sim_exo_on_a_missing_interface_is_one_line() -> None:
    r = run("sim-exo", "--interface", "socketcan", "--channel", "nosuchcan9", "--duration",
            "0.1")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "nosuchcan9" in r.stderr


def test_sim_fault_without_a_simulator_is_one_line(tmp_path: Path) -> None:
    r = run("sim-fault", "--control", str(tmp_path / "none.sock"), "status")
    assert r.returncode == 2 and "none.sock" in r.stderr
    assert "Traceback" not in r.stderr
