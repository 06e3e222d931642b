"""Enrollment: the script, the take checks, the session with re-prompts, the folder source."""

from __future__ import annotations

import csv
import itertools

import numpy as np
import pytest

from appliance.speech.capture import write_wav
from appliance.speech.enrollment import (
    PAPER_COMMANDS,
    FolderTakes,
    ManifestError,
    Step,
    TerminalProgress,
    check_take,
    enrollment_script,
    run_session,
)

CMD = Step("cmd00-stand", "command", "robot, stand up", "wake:stand")


def _speechlike(seconds: float = 1.0, peak: float = 8000.0, lead_s: float = 0.4,
                seed: int = 0) -> np.ndarray:
    """Harmonic bursts (syllables) with quiet pauses around: passes as speech for the
    level checks, which is all these tests look at."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * 16000)) / 16000
    voiced = np.sin(2 * np.pi * 140 * t) + 0.5 * np.sin(2 * np.pi * 280 * t)
    env = (np.sin(2 * np.pi * 3 * t) > 0).astype(float)
    x = voiced * env * peak / 1.5
    pad = np.zeros(int(lead_s * 16000))
    out = np.concatenate([pad, x, pad]) + rng.normal(0, 20, len(x) + 2 * len(pad))
    return np.clip(out, -32768, 32767).astype(np.int16)


def test_script_covers_every_paper_phrase_and_each_intent_takes_times():
    steps = enrollment_script(3)
    assert steps[0].kind == "background"
    commands = [s for s in steps if s.kind == "command"]
    for intent, phrases in PAPER_COMMANDS.items():
        mine = [s for s in commands if s.label == f"wake:{intent}"]
        assert len(mine) == max(3, len(phrases))
        assert {s.text for s in mine} == {f"robot, {p}" for p in phrases}
    # Round-robin: no command twice in a row while others remain (walk's extra phrases end it).
    first = commands[: 3 * len(PAPER_COMMANDS)]
    assert all(a.label != b.label for a, b in itertools.pairwise(first))
    negatives = {s.label for s in steps if s.kind == "negative"}
    assert {"wake_other", "none", "wake_only"} <= negatives
    assert len({s.key for s in steps}) == len(steps)
    with pytest.raises(ValueError):
        enrollment_script(0)


@pytest.mark.parametrize(("samples", "reason"), [
    (np.zeros(100, np.int16), "empty"),
    (np.zeros(16000, np.int16), "too quiet"),
    ((_speechlike(peak=200.0)), "too quiet"),
    (np.clip(_speechlike(peak=30000.0).astype(np.int32) * 3, -32768, 32767).astype(np.int16),
     "clipped"),
    (np.random.default_rng(1).normal(0, 3000, 32000).astype(np.int16), "only noise"),
    (_speechlike(seconds=6.0), "too long"),
])
def test_unusable_takes_are_refused_with_the_reason(samples, reason):
    check = check_take(samples, CMD, noise_floor_db=-60.0)
    assert not check.ok and check.reason == reason


def test_a_good_take_passes_and_one_heard_as_another_command_is_flagged():
    x = _speechlike()
    assert check_take(x, CMD, noise_floor_db=-60.0).ok
    check = check_take(x, CMD, noise_floor_db=-60.0, heard=lambda _: ("wake:walk", 0.97))
    assert not check.ok and check.reason == "sounded like walk"
    # Unsure, or the prompted command: kept.
    assert check_take(x, CMD, noise_floor_db=-60.0, heard=lambda _: ("wake:walk", 0.6)).ok
    assert check_take(x, CMD, noise_floor_db=-60.0, heard=lambda _: ("wake:stand", 0.99)).ok


class ScriptedWearer:
    """Gives a bad take first for chosen steps, then a good one; records the reasons."""

    def __init__(self, bad_first: dict[str, np.ndarray]) -> None:
        self.bad_first = bad_first
        self.reasons: list[tuple[str, int, str]] = []

    def record(self, step, attempt, reason):
        self.reasons.append((step.key, attempt, reason))
        if step.kind == "background":
            return np.random.default_rng(2).normal(0, 30, 160000).astype(np.int16)
        if attempt == 1 and step.key in self.bad_first:
            return self.bad_first[step.key]
        return _speechlike(seed=attempt)


def test_session_reprompts_with_the_reason_and_keeps_the_good_take():
    steps = enrollment_script(1)[:4]
    wearer = ScriptedWearer({steps[2].key: np.zeros(16000, np.int16)})
    lines: list[str] = []
    session = run_session(steps, wearer, [TerminalProgress(lines.append)])
    assert (steps[2].key, 2, "too quiet") in wearer.reasons
    assert [t.key for t in session.takes] == [s.key for s in steps[1:]]
    assert session.refused == [(steps[2].key, "too quiet")] and not session.missing
    assert session.background.size == 160000
    assert f"take 3 of 4: say \"{steps[2].text}\" (attempt 2)" in lines
    assert "  again: too quiet" in lines and lines[-1] == "enrollment complete"


def test_a_take_that_never_passes_is_missing_not_learnt():
    steps = enrollment_script(1)[:3]
    wearer = ScriptedWearer({})
    wearer.record = lambda step, attempt, reason: (  # type: ignore[method-assign]
        np.random.default_rng(3).normal(0, 30, 160000).astype(np.int16)
        if step.kind == "background" else np.zeros(8000, np.int16))
    session = run_session(steps, wearer, [], max_attempts=2)
    assert session.missing == [s.key for s in steps[1:]] and not session.takes
    assert session.attempts == 1 + 2 * 2


def _two_attempts_manifest(folder, key: str) -> None:
    """manifest.csv naming a.wav and b.wav as the first and second attempts of ``key``."""
    with (folder / "manifest.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["wav", "key"])
        w.writerow(["a.wav", key])
        w.writerow(["b.wav", key])


def test_folder_source_reads_attempts_in_order_and_refuses_bad_manifests(tmp_path):
    steps = enrollment_script(1)
    write_wav(tmp_path / "a.wav", np.zeros(8000, np.int16))
    write_wav(tmp_path / "b.wav", _speechlike())
    _two_attempts_manifest(tmp_path, steps[1].key)
    src = FolderTakes(tmp_path, steps)
    assert src.record(steps[1], 1, "").size == 8000
    assert src.record(steps[1], 2, "too quiet").size == _speechlike().size
    assert src.record(steps[1], 3, "") is None and src.record(steps[2], 1, "") is None
    (tmp_path / "manifest.csv").write_text("wav,key\nb.wav,no-such-step\n")
    with pytest.raises(ManifestError, match="no step"):
        FolderTakes(tmp_path, steps)
    (tmp_path / "manifest.csv").write_text(f"wav,key\n../x.wav,{steps[1].key}\n")
    with pytest.raises(ManifestError, match="outside"):
        FolderTakes(tmp_path, steps)
    (tmp_path / "manifest.csv").write_text(f"wav,key\nmissing.wav,{steps[1].key}\n")
    with pytest.raises(ManifestError, match="line 2"):
        FolderTakes(tmp_path, steps)
    (tmp_path / "manifest.csv").unlink()
    with pytest.raises(ManifestError, match="missing"):
        FolderTakes(tmp_path, steps)


def test_folder_takes_from_a_recorder_are_read_and_a_corrupt_float_one_refused(tmp_path):
    """A therapist's recorder writes 24-bit extensible or float WAVs at 48 kHz, which Python's
    wave module refuses; they are takes like any other. One with a NaN is a manifest error
    naming its line, not a take."""
    import soundfile

    steps = enrollment_script(1)
    speech = _speechlike().astype(np.float64) / 32768.0
    x48 = np.repeat(speech, 3)  # 48 kHz
    soundfile.write(tmp_path / "a.wav", x48, 48000, subtype="PCM_24", format="WAVEX")
    soundfile.write(tmp_path / "b.wav", np.stack([x48, x48], axis=1), 48000, subtype="FLOAT")
    _two_attempts_manifest(tmp_path, steps[1].key)
    src = FolderTakes(tmp_path, steps)
    for attempt in (1, 2):
        take = src.record(steps[1], attempt, "")
        assert take is not None and abs(take.size - speech.size) <= 2
        n = speech.size - 2
        assert np.corrcoef(take[:n].astype(float), speech[:n])[0, 1] > 0.95
    x48[100] = np.nan
    soundfile.write(tmp_path / "b.wav", x48, 48000, subtype="FLOAT")
    with pytest.raises(ManifestError, match=r"line 3: .*b\.wav: samples that are not finite"):
        FolderTakes(tmp_path, steps)


def test_a_spreadsheets_folder_manifest_is_read(tmp_path):
    """The therapist's manifest saved by a spreadsheet: a byte order mark, CRLF line ends."""
    steps = enrollment_script(1)
    write_wav(tmp_path / "a.wav", _speechlike())
    (tmp_path / "manifest.csv").write_bytes(
        f"wav,key\r\na.wav,{steps[1].key}\r\n".encode("utf-8-sig"))
    take = FolderTakes(tmp_path, steps).record(steps[1], 1, "")
    assert take is not None and take.size == _speechlike().size
