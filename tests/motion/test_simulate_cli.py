from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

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
    applied = [(r["t_s"], r["intent"], r["intent_result"]) for r in rows if r["intent"]]
    assert [a[1] for a in applied] == ["stand", "walk", "speed_up", "slow_down", "stop", "sit"]
    assert all(a[2] == "accepted" for a in applied)
    states = {r["state"] for r in rows}
    assert states == {"sit", "standing_up", "stand", "initiation", "walk", "completion",
                      "sitting_down"}
    assert rows[-1]["state"] == "sit"
    for r in rows:
        for j in ("rh", "rk", "ra", "lh", "lk", "la"):
            assert r[f"q_cmd_{j}_deg"] and r[f"q_meas_{j}_deg"]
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


def _run(tmp_path: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "appliance.cli", *argv], capture_output=True,
                          text=True, cwd=tmp_path)


def _one_line_error(proc: subprocess.CompletedProcess[str], expected: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert expected in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_csv_header_names_its_units() -> None:
    assert CSV_COLUMNS[0] == "t_s" and "omega_rad_s" in CSV_COLUMNS
    angles = [c for c in CSV_COLUMNS if c.startswith(("q_", "theta_"))]
    assert len(angles) == 24 and all(c.endswith(("_deg", "_rad")) for c in angles)


@pytest.mark.parametrize(("script", "expected"), [
    ("", "the script is empty"),
    ("   ", "the script is empty"),
    ("0:stand 60:sit", "at or after the end of the run (50 s)"),
    ("5:walk 0:stand", "put the items in time order"),
    ("-1:stand", "time must be >= 0 s"),
    ("nan:stand", "is not a finite number"),
    ("0:stand 49.995:sit", "comes after the last tick of the run (49.99 s)"),
    ("inf:stand", "is not a finite number"),
])
def test_script_mistakes_are_refused_before_the_run(tmp_path: Path, script: str,
                                                    expected: str) -> None:
    proc = _run(tmp_path, "simulate", "--script", script, "--duration", "50", "--out", "x.csv")
    _one_line_error(proc, expected)
    assert not (tmp_path / "x.csv").exists()


def test_a_run_shorter_than_two_ticks_is_refused(tmp_path: Path) -> None:
    proc = _run(tmp_path, "simulate", "--script", "0:stand", "--duration", "0.004",
                "--out", "x.csv", "--plot", "x.png")
    _one_line_error(proc, "shorter than two control periods")


def test_an_output_that_cannot_be_written_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "locked.csv").write_text("")
    (tmp_path / "locked.csv").chmod(0o444)
    proc = _run(tmp_path, "simulate", "--script", "0:stand", "--duration", "1",
                "--out", "x.csv", "--plot", "/proc/x.png")
    _one_line_error(proc, "x.png")
    if os.geteuid() != 0:  # root may write a read-only file
        proc = _run(tmp_path, "simulate", "--script", "0:stand", "--duration", "1",
                    "--out", "locked.csv")
        _one_line_error(proc, "not writable")


@pytest.mark.parametrize("duration", ["0", "-3", "nan", "90000"])
def test_duration_out_of_range_says_the_range(tmp_path: Path, duration: str) -> None:
    proc = _run(tmp_path, "simulate", "--script", "0:stand", f"--duration={duration}",
                "--out", "x.csv")
    _one_line_error(proc, "must be more than 0 s and at most 86400 s")


def test_output_paths_are_checked_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    cases = [
        (["--out", "x.csv", "--plot", "x.xyz"], "must end in .png, .svg, .pdf"),
        (["--out", "adir"], "is a folder"),
        (["--out", "afile/x.csv"], "is not a folder"),
        (["--out", "missing/x.csv"], "does not exist (create it first)"),
        (["--out", "x.csv", "--plot", "missing/x.png"], "does not exist"),
    ]
    for extra, expected in cases:
        proc = _run(tmp_path, "simulate", "--script", "0:stand", "--duration", "1", *extra)
        _one_line_error(proc, expected)
    assert not (tmp_path / "missing").exists()
    assert not (tmp_path / "x.csv").exists()


def test_two_intents_on_one_tick_are_reported_one_per_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "x.csv"
    assert main(["simulate", "--script", "0:stand 0:stand", "--duration", "1",
                 "--out", str(out)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if " s  stand" in line]
    assert len(lines) == 2
    assert lines[0].endswith("accepted") and "refused: already standing up" in lines[1]


def test_help_lists_intents_and_profiles() -> None:
    proc = subprocess.run([sys.executable, "-m", "appliance.cli", "simulate", "--help"],
                          capture_output=True, text=True, check=True)
    text = " ".join(proc.stdout.split())
    for name in ("stand", "sit", "walk", "stop", "speed_up", "slow_down", "h3_default",
                 "paper_table2"):
        assert name in text


def test_figure_shows_refused_intents_and_speed(tmp_path: Path) -> None:
    png, svg = tmp_path / "run.png", tmp_path / "run.svg"
    for fig in (png, svg):
        assert main(["simulate", "--script", "0:stand 5:walk 8:speed_up 12:stand 15:stop",
                     "--duration", "20", "--out", str(tmp_path / "x.csv"),
                     "--plot", str(fig)]) == 0
    text = svg.read_text()
    assert "stand \u2717 refused" in text  # the label of the refused intent itself
    assert "CPG frequency omega" in text and "upright" in text
    assert png.read_bytes()[:4] == b"\x89PNG"
