import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from speech_helpers import DEMO_DIR

from appliance.speech.edit_distance import edit_distance
from appliance.speech.evaluation.scoring import (
    ManifestError,
    ManifestRow,
    Summary,
    TrialResult,
    percentile,
    read_manifest,
)


def test_edit_distance():
    assert edit_distance(["robot", "stop", "now"], ["robot", "stop"]) == 1
    assert edit_distance(["a", "b", "c"], ["x", "b", "c", "d"]) == 2
    assert edit_distance([], ["a"]) == 1


def test_manifest_errors_name_the_line(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("wav,transcript,intent\na.wav,robot stop,stop\nb.wav,robot fly,fly\n")
    with pytest.raises(ManifestError, match="line 3"):
        read_manifest(m)
    m.write_text("file,text\n")
    with pytest.raises(ManifestError, match="line 1"):
        read_manifest(m)


def test_a_spreadsheets_manifest_is_read(tmp_path):
    """A CSV saved by a spreadsheet: a byte order mark before the header, CRLF line ends."""
    m = tmp_path / "m.csv"
    m.write_bytes("wav,transcript,intent\r\na.wav,robot stop,Stop\r\n".encode("utf-8-sig"))
    (row,) = read_manifest(m)
    assert row.wav == tmp_path / "a.wav" and row.intent == "stop"


def _trial(intent, fired, hyp="", latency=None):
    row = ManifestRow(DEMO_DIR / "x.wav", "robot stop" if intent else "hello", intent)
    return TrialResult(row, fired, hyp, latency, 0.1, 1.0)


def test_scoring_rules():
    s = Summary()
    s.add(_trial("stop", ["stop"], "robot stop", 100.0))
    s.add(_trial("stop", [], "robot"))  # missed
    s.add(_trial("stop", ["stop", "walk"], "robot stop walk"))  # extra intent: error
    s.add(_trial(None, []))
    s.add(_trial(None, ["slow_down"]))
    m = s.metrics()
    assert m["ier"] == round(2 / 3, 4)
    assert m["false_activation_rate"] == 0.5
    assert m["wer"] == round((0 + 1 + 1) / 6, 4)
    assert m["latency_ms_p50"] == 100.0 and m["rtf"] == 0.1
    assert percentile([1.0, 2.0, 3.0, 4.0], 50) == 2.5


def test_eval_speech_cli_on_demo_files(tmp_path):
    for name in ("01_sit.wav", "06_stop.wav"):
        shutil.copy(DEMO_DIR / name, tmp_path / name)
    import numpy as np

    from appliance.speech.capture import write_wav

    write_wav(tmp_path / "silence.wav", np.zeros(32000, np.int16))
    (tmp_path / "m.csv").write_text(
        "wav,transcript,intent,condition\n01_sit.wav,robot sit down,sit,clean\n"
        "06_stop.wav,robot stop,stop,clean\nsilence.wav,,none,nonspeech\n")
    r = subprocess.run([sys.executable, "-m", "appliance.cli", "eval-speech",
                        str(tmp_path / "m.csv"), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    summary = json.loads(lines[-1])
    assert set(summary) == {"utterances", "wer", "ier", "false_activation_rate",
                            "latency_ms_p50", "latency_ms_p95", "rtf"}
    assert summary["utterances"] == 3 and summary["ier"] == 0.0
    assert summary["false_activation_rate"] == 0.0
    assert any(line.startswith("clean") for line in lines)
    assert any(line.startswith("nonspeech") for line in lines)


def test_cli_unreadable_wav_is_one_line_nonzero(tmp_path):
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"garbage")
    r = subprocess.run([sys.executable, "-m", "appliance.cli", "transcribe", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "bad.wav" in r.stderr
    assert "Traceback" not in r.stderr


def test_table_prints_the_totals_once() -> None:
    from appliance.speech.evaluation.scoring import Summary, format_table

    one = format_table(Summary(), {"(none)": Summary()})
    assert one.count("\n") == 2 and "total" not in one
    two = format_table(Summary(), {"clean": Summary(), "fan5": Summary()})
    assert two.count("total") == 1 and "ALL" not in two


def test_manifest_format_is_in_the_help_and_the_docs() -> None:
    from appliance.speech.evaluation.scoring import MANIFEST_FORMAT

    out = subprocess.run([sys.executable, "-m", "appliance.cli", "eval-speech", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert MANIFEST_FORMAT.strip() in out
    docs = (Path(__file__).resolve().parents[2] / "docs" / "speech.md").read_text()
    assert MANIFEST_FORMAT.strip() in docs


def test_a_wrong_file_is_a_non_command_that_fired_or_a_command_not_fired_as_itself():
    def trial(intent, fired, heard=""):
        return TrialResult(ManifestRow(Path("a.wav"), "", intent), fired, heard, None, 0, 1)

    assert not trial("stop", ["stop"]).wrong
    assert trial("stop", []).wrong and trial("stop", ["stop", "stop"]).wrong
    assert trial("walk", ["slow_down"]).wrong
    assert not trial(None, []).wrong and trial(None, ["sit"]).wrong
    assert trial(None, ["sit"], "robot sit").describe() == \
        "a.wav: expected none, fired ['sit'], heard 'robot sit'"
