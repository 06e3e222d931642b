"""The DET plot of ``eval-speech --plot``: its points, and that every engine gets one."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from appliance.speech.capture import write_wav
from appliance.speech.evaluation.scoring import ManifestRow, TrialResult, det_points
from tests.speech.speech_helpers import DEMO_DIR


def _trial(intent: str | None, scores: tuple[tuple[str, float], ...]) -> TrialResult:
    row = ManifestRow(Path("x.wav"), "", intent, "clean")
    return TrialResult(row, [], "", None, 0.0, 1.0, scores)


def test_det_points_trade_false_accepts_for_false_rejects():
    trials = [
        _trial("stop", (("wake:stop", 0.9),)),
        _trial("walk", (("wake:walk", 0.5),)),
        _trial("sit", (("wake:stand", 0.8),)),  # another command: never an accept of sit
        _trial(None, (("wake:walk", 0.6),)),
        _trial(None, (("none", 0.0),)),  # nothing fired: never a false accept
        _trial("stop", ()),  # an engine that recorded nothing: skipped
    ]
    points = det_points(trials, steps=10)
    by_th = {round(th, 1): (far, frr) for th, far, frr in points}
    assert by_th[0.0] == (0.5, 1 / 3)  # what fired fires; sit was heard as stand
    assert by_th[0.6] == (0.5, 2 / 3)
    assert by_th[0.7] == (0.0, 2 / 3)
    assert by_th[1.0] == (0.0, 1.0)
    fars = [far for _, far, _ in points]
    frrs = [frr for _, _, frr in points]
    assert fars == sorted(fars, reverse=True) and frrs == sorted(frrs)


def test_engines_without_class_scores_get_a_det_plot_from_what_fired(tmp_path, capsys):
    from appliance.cli import main

    rng = np.random.default_rng(0)
    write_wav(tmp_path / "room.wav", (rng.standard_normal(32000) * 30).astype(np.int16))
    manifest = tmp_path / "m.csv"
    manifest.write_text("wav,transcript,intent,condition\n"
                        f"{DEMO_DIR / '06_stop.wav'},robot stop,stop,clean\n"
                        f"{tmp_path / 'room.wav'},,none,clean\n")
    png = tmp_path / "det.png"
    assert main(["eval-speech", str(manifest), "--engine", "pocketsphinx",
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {png} (from the fired events' confidence" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "2 files" in out
