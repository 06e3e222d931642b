from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from appliance.cli import main
from appliance.motion.simulate import CSV_COLUMNS


def test_simulate_command_writes_csv_and_plot(tmp_path: Path, capsys) -> None:
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["simulate", "--script", "0:stand 5:walk 15:speed_up 25:slow_down 35:stop 42:sit",
               "--duration", "50", "--out", str(out), "--plot", str(png)])
    assert rc == 0
    rows = list(csv.DictReader(out.open()))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert len(rows) == 5000
    assert rows[0]["intent"] == "stand" and rows[0]["intent_result"] == "accepted"
    applied = [(r["t"], r["intent"], r["intent_result"]) for r in rows if r["intent"]]
    assert [a[1] for a in applied] == ["stand", "walk", "speed_up", "slow_down", "stop", "sit"]
    assert all(a[2] == "accepted" for a in applied)
    states = {r["state"] for r in rows}
    assert states == {"sit", "standing_up", "stand", "initiation", "walk", "completion",
                      "sitting_down"}
    assert rows[-1]["state"] == "sit"
    for r in rows:
        for j in ("rh", "rk", "ra", "lh", "lk", "la"):
            assert r[f"q_cmd_{j}"] and r[f"q_meas_{j}"]
    assert png.stat().st_size > 20_000
    assert "limiter:" in capsys.readouterr().out


def test_refused_intent_is_written_with_reason(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    assert main(["simulate", "--script", "0:walk 1:speed_up", "--duration", "2",
                 "--out", str(out)]) == 0
    rows = [r for r in csv.DictReader(out.open()) if r["intent"]]
    assert rows[0]["intent_result"].startswith("refused: walking starts only from standing")
    assert rows[1]["intent_result"] == "refused: speed changes only while walking"


def test_bad_script_is_one_line_error(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "appliance.cli", "simulate", "--script", "0:fly",
         "--duration", "5", "--out", str(tmp_path / "x.csv")],
        capture_output=True, text=True)
    assert proc.returncode == 2
    assert "unknown intent 'fly'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_config_is_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[motion]\ncontrol_period_s = 'fast'\n")
    proc = subprocess.run(
        [sys.executable, "-m", "appliance.cli", "simulate", "--script", "0:stand",
         "--duration", "1", "--out", str(tmp_path / "x.csv"), "--config", str(bad)],
        capture_output=True, text=True)
    assert proc.returncode == 2
    assert "motion.control_period_s" in proc.stderr and "Traceback" not in proc.stderr
