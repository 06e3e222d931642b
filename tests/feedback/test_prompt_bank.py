"""The rendered prompts: reproducible from the phrase list, and refused (naming the file)
when missing, corrupt or out of date, in which case the voice process runs silent."""

from __future__ import annotations

import json
import logging
import shutil
import wave
from pathlib import Path

import pytest

from appliance.feedback.outcomes import OUTCOMES, WAKE
from appliance.feedback.prompt_bank import PromptError, load_prompt_bank
from appliance.feedback.prompt_list import load_prompt_list
from appliance.feedback.prompt_render import PACKAGED_PROMPTS_DIR, file_name, render_language
from appliance.feedback.voice_feedback import open_headset_feedback

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def lang():  # type: ignore[no-untyped-def]
    return load_prompt_list().language("en")


def test_shipped_prompts_load_with_every_outcome(lang) -> None:  # type: ignore[no-untyped-def]
    bank = load_prompt_bank(lang, volume_db=-6.0)
    assert set(bank.sounds) == OUTCOMES and bank.rate_hz == 16000
    for outcome, sound in bank.sounds.items():
        seconds = len(sound) / bank.rate_hz
        assert 0.1 < seconds < 2.0, (outcome, seconds)  # short: heard while walking
        assert 0.3 * 32767 < abs(sound).max() < 0.6 * 32767  # -3 dBFS rendered, -6 dB applied
    with wave.open(str(PACKAGED_PROMPTS_DIR / "en" / file_name(WAKE))) as w:
        assert w.getnframes() / w.getframerate() < 0.25  # the earcon is brief


def test_rendering_reproduces_the_shipped_files(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """`make prompts` on this machine gives byte-identical files: the shipped ones are what
    the phrase list says, not a leftover of an older list."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (apt-get install espeak-ng)")
    fresh = render_language(lang, tmp_path / "en")
    shipped = json.loads((PACKAGED_PROMPTS_DIR / "en" / "manifest.json").read_text())
    assert {k: v["sha256"] for k, v in fresh["prompts"].items()} == {
        k: v["sha256"] for k, v in shipped["prompts"].items()}


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(PACKAGED_PROMPTS_DIR / "en", tmp_path / "en")
    return tmp_path


def test_missing_file_is_named(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    d = _copy(tmp_path)
    (d / "en" / "accepted_walk.wav").unlink()
    with pytest.raises(PromptError, match=r"accepted_walk\.wav: prompt file missing"):
        load_prompt_bank(lang, d)


def test_corrupt_file_fails_its_checksum(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    d = _copy(tmp_path)
    f = d / "en" / "safety_estop.wav"
    data = bytearray(f.read_bytes())
    data[200] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(PromptError, match=r"safety_estop\.wav: checksum differs"):
        load_prompt_bank(lang, d)


def test_not_a_wav_with_a_matching_checksum_is_refused(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import hashlib

    d = _copy(tmp_path)
    f = d / "en" / "accepted_sit.wav"
    f.write_bytes(b"RIFF garbage")
    manifest = json.loads((d / "en" / "manifest.json").read_text())
    manifest["prompts"]["accepted.sit"]["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (d / "en" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(PromptError, match=r"accepted_sit\.wav: not a readable WAV"):
        load_prompt_bank(lang, d)


def test_a_wav_whose_chunk_claims_more_than_the_file_is_refused(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """wave raises a bare RuntimeError on such a chunk: a PromptError at start, not a
    traceback."""
    import hashlib

    d = _copy(tmp_path)
    f = d / "en" / "accepted_sit.wav"
    head = f.read_bytes()[:36]  # RIFF header and the fmt chunk
    f.write_bytes(head + b"LIST" + (10**6).to_bytes(4, "little") + b"INFO")
    manifest = json.loads((d / "en" / "manifest.json").read_text())
    manifest["prompts"]["accepted.sit"]["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (d / "en" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(PromptError, match=r"accepted_sit\.wav: not a readable WAV"):
        load_prompt_bank(lang, d)


def test_prompts_out_of_date_with_the_phrase_list(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    d = _copy(tmp_path)
    manifest = json.loads((d / "en" / "manifest.json").read_text())
    manifest["prompts"]["accepted.walk"]["phrase"] = "marching"
    (d / "en" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(PromptError, match=r"rendered from 'marching'.*says 'walking'"):
        load_prompt_bank(lang, d)


def test_missing_or_foreign_manifest(lang, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    d = _copy(tmp_path)
    (d / "en" / "manifest.json").write_text('{"version": 99}')
    with pytest.raises(PromptError, match="not a version 1 prompt manifest"):
        load_prompt_bank(lang, d)
    (d / "en" / "manifest.json").unlink()
    with pytest.raises(PromptError, match=r"manifest\.json: missing"):
        load_prompt_bank(lang, d)


def test_voice_process_runs_silent_with_a_clear_error(tmp_path: Path,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    d = _copy(tmp_path / "prompts")
    (d / "en" / "refused_estop.wav").unlink()
    cfg = (REPO / "config" / "exovoice.toml").read_text().replace(
        'prompts_path = ""', f'prompts_path = "{REPO / "config" / "prompts.toml"}"\n'
        f'prompts_dir = "{d}"')
    (tmp_path / "exovoice.toml").write_text(cfg)
    shutil.copytree(REPO / "config" / "profiles", tmp_path / "profiles")
    with caplog.at_level(logging.ERROR):
        feedback = open_headset_feedback(tmp_path / "exovoice.toml", output="clocked",
                                         socket_path=tmp_path / "fb.sock")
    assert feedback is None
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "refused_estop.wav" in errors[0] and "silent" in errors[0]
    assert all(r.exc_info is None for r in caplog.records)  # no traceback
