"""Wearer profiles on disk: names, atomic replacement, checks at load, list and delete."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from appliance.speech.command_model import SHIPPED_MODEL_DIR, load_command_model
from appliance.speech.wearer_profile import (
    ProfileError,
    check_wearer_name,
    delete_profile,
    list_profiles,
    load_profile,
    write_profile,
)


def _build(folder: Path) -> dict:
    load_command_model(SHIPPED_MODEL_DIR).save(folder / "model")
    (folder / "takes").mkdir()
    (folder / "takes" / "takes.csv").write_text("wav,key,label\n")
    (folder / "report.json").write_text("{}\n")
    return {"report": {"takes": 0}}


@pytest.mark.parametrize("name", ["", "1anna", "anna smith", "../etc", "a/b", "x" * 40,
                                  "anna;rm", ".hidden", "ánna"])
def test_names_that_are_not_plain_identifiers_are_refused(name):
    with pytest.raises(ProfileError, match="plain identifier"):
        check_wearer_name(name)


def test_written_profile_loads_and_is_private(tmp_path):
    profile = write_profile(tmp_path, "anna", _build)
    assert profile.name == "anna" and (tmp_path / "anna").is_symlink()
    assert load_profile(tmp_path, "anna").model_dir == profile.path / "model"
    for p in [profile.path, *profile.path.rglob("*")]:
        mode = stat.S_IMODE(os.stat(p).st_mode)
        assert mode == (0o700 if p.is_dir() else 0o600), p
    assert stat.S_IMODE(os.stat(tmp_path).st_mode) == 0o700


def test_a_failed_write_leaves_the_previous_profile_in_use(tmp_path):
    first = write_profile(tmp_path, "anna", _build)

    def interrupted(folder: Path) -> dict:
        _build(folder)
        raise KeyboardInterrupt  # Ctrl-C in the middle of adaptation

    with pytest.raises(KeyboardInterrupt):
        write_profile(tmp_path, "anna", interrupted)
    assert load_profile(tmp_path, "anna").path == first.path
    assert not list(tmp_path.glob("*.partial"))


def test_a_new_profile_replaces_the_old_one_and_its_folder(tmp_path):
    first = write_profile(tmp_path, "anna", _build)
    second = write_profile(tmp_path, "anna", _build)
    assert second.path != first.path and not first.path.exists()
    assert load_profile(tmp_path, "anna").path == second.path


@pytest.mark.parametrize("damage", ["delete_model", "corrupt_weights", "corrupt_meta",
                                    "other_wearer", "delete_take_list"])
def test_damaged_profiles_are_refused_with_a_reason(tmp_path, damage):
    p = write_profile(tmp_path, "anna", _build).path
    if damage == "delete_model":
        (p / "model" / "command_model.npz").unlink()
    elif damage == "corrupt_weights":
        with (p / "model" / "command_model.npz").open("r+b") as fh:
            fh.seek(200)
            fh.write(b"\x00\x01\x02\x03")
    elif damage == "corrupt_meta":
        (p / "profile.json").write_text("{not json")
    elif damage == "other_wearer":
        meta = json.loads((p / "profile.json").read_text())
        meta["wearer"] = "bob"
        (p / "profile.json").write_text(json.dumps(meta))
    else:
        (p / "takes" / "takes.csv").unlink()
    with pytest.raises(ProfileError) as err:
        load_profile(tmp_path, "anna")
    assert "anna" in str(err.value)
    [(name, profile, why)] = list_profiles(tmp_path)
    assert name == "anna" and profile is None and why


def test_delete_removes_link_folder_and_recordings(tmp_path):
    p = write_profile(tmp_path, "anna", _build).path
    write_profile(tmp_path, "bob", _build)
    assert delete_profile(tmp_path, "anna")
    assert not (tmp_path / "anna").exists() and not p.exists()
    assert [n for n, _, _ in list_profiles(tmp_path)] == ["bob"]
    assert not delete_profile(tmp_path, "anna")
    with pytest.raises(ProfileError):
        load_profile(tmp_path, "anna")


def test_missing_profile_says_how_to_make_one(tmp_path):
    with pytest.raises(ProfileError, match="exovoice enroll --wearer carl"):
        load_profile(tmp_path, "carl")


def test_a_profile_with_neither_a_model_nor_templates_is_refused(tmp_path):
    """Every listed file can match its sha256 and the profile still adapt nothing."""
    def empty(folder: Path) -> dict:
        (folder / "takes").mkdir()
        (folder / "takes" / "takes.csv").write_text("wav,key,label\n")
        (folder / "report.json").write_text("{}\n")
        return {"report": {"takes": 0}}

    with pytest.raises(ProfileError, match="neither an adapted model nor Whisper templates"):
        write_profile(tmp_path, "anna", empty)  # checked before it is put in use
    with pytest.raises(ProfileError, match="no profile for wearer"):
        load_profile(tmp_path, "anna")


def test_a_profile_with_templates_only_loads_without_a_model(tmp_path):
    from appliance.speech.wearer_templates import TEMPLATES_FILE

    def templates_only(folder: Path) -> dict:
        (folder / TEMPLATES_FILE).write_bytes(b"checked by wearer_templates when loaded")
        (folder / "report.json").write_text("{}\n")
        return {"report": {"takes": 0}}

    write_profile(tmp_path, "anna", templates_only)
    assert not load_profile(tmp_path, "anna").has_model
