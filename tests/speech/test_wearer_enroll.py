"""Enrollment end to end through the command line: real synthetic takes (Flite) in a
--from-dir folder, adaptation, the Whisper templates, the profile on disk, eval-speech
--wearer, the pipeline's fallback to the generic model when the profile is damaged, list and
delete."""

from __future__ import annotations

import csv
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from appliance.cli import main
from appliance.speech.capture import write_wav
from appliance.speech.tts import Voice, synthesize

pytestmark = pytest.mark.skipif(shutil.which("flite") is None, reason="flite not installed")

WEARER_VOICE = Voice("flite", "kal16")


@pytest.fixture(scope="module")
def enrolled(tmp_path_factory):
    from appliance.speech.enrollment_synth import write_synthetic_takes

    root = tmp_path_factory.mktemp("wearer")
    takes = root / "takes"
    write_synthetic_takes(WEARER_VOICE, takes, seed=41, takes=1)
    profiles = root / "wearers"
    config = root / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{profiles}"\n')
    # Both parts: the whisper engine's templates and (asked for) the embedding model.
    rc = main(["enroll", "--wearer", "anna", "--from-dir", str(takes), "--takes", "1",
               "--config", str(config), "--no-leds", "--embedding-model"])
    assert rc == 0
    return root, profiles, config


def test_with_the_whisper_engine_enrollment_makes_templates_only(enrolled, tmp_path, caplog,
                                                                capsys):
    """The default: no embedding model is fitted (it would cost a minute more on a Pi 4),
    each take runs through Whisper once (the take check's run is kept), the embedding engine
    refuses such a profile with a logged reason, and whisper runs with its templates."""
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.wearer_profile import load_profile

    root, _, _ = enrolled
    profiles = tmp_path / "wearers"
    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{profiles}"\nwearer = "ben"\n')
    assert main(["enroll", "--wearer", "ben", "--from-dir", str(root / "takes"), "--takes",
                 "1", "--config", str(config), "--no-leds"]) == 0
    out = capsys.readouterr().out
    assert "default engine (whisper)" in out and "embedding model" not in out
    profile = load_profile(profiles, "ben")
    assert not profile.has_model and not (profile.path / "model").exists()
    report = json.loads((profile.path / "report.json").read_text())
    assert "held_back_adapted" not in report
    assert report["held_back_default_profile"]["commands"] >= 5
    # Every take ran once: the command takes during the check, the rest after it.
    negatives = sum(1 for p in (profile.path / "takes").glob("neg*.wav"))
    assert report["cpu_s"]["templates_take_runs"] == negatives
    assert 0 < report["cpu_s"]["templates"] == report["cpu_s"]["total"]
    with caplog.at_level(logging.WARNING, logger="appliance.speech.pipeline"):
        embedding = SpeechPipeline.from_config(config, engine="embedding", wearer="ben")
    assert embedding.engine == "embedding" and embedding.config.wearer == ""
    assert embedding.config.command_model_dir is None
    assert any("no adapted model for the embedding engine" in r.getMessage()
               for r in caplog.records)
    whisper = SpeechPipeline.from_config(config)
    assert whisper.config.wearer == "ben"
    assert whisper.recognizer.templates is not None  # type: ignore[attr-defined]


def test_enroll_writes_a_private_checked_profile_with_a_report(enrolled, capsys):
    from appliance.speech.wearer_profile import load_profile

    _, profiles, _ = enrolled
    profile = load_profile(profiles, "anna")
    report = json.loads((profile.path / "report.json").read_text())
    assert report["takes"] >= 20 and report["held_back"]
    for key in ("held_back_generic", "held_back_adapted", "held_back_default",
                "held_back_default_profile"):
        assert report[key]["commands"] >= 5
    assert report["held_back_default"]["engine"] == "whisper"  # the generic default engine
    # The default engine's second opinion: every take that gave an utterance, commands
    # under their intent, negatives as "none".
    from appliance.speech.wearer_templates import TEMPLATES_FILE, WearerTemplates
    from appliance.speech.whisper_model import weights_sha256

    templates = WearerTemplates.load(profile.path / TEMPLATES_FILE, weights_sha256(),
                                     ["maintain", "stand", "sit", "stop", "walk",
                                      "slow_down", "speed_up"])
    assert len(templates.labels) >= report["takes"] - 2
    assert set(templates.intents) == {"maintain", "stand", "sit", "stop", "walk",
                                      "slow_down", "speed_up"}
    assert "none" in templates.labels
    assert TEMPLATES_FILE in profile.meta["files"]  # sealed with the rest
    # Adapted thresholds are never below the generic model's.
    assert all(t["threshold"] >= t["generic"] for t in report["thresholds"].values())
    assert (profile.path / "takes" / "takes.csv").is_file()
    assert len(list((profile.path / "takes").glob("*.wav"))) == report["takes"] + 1
    assert oct((profile.path / "takes" / "cmd00-maintain.wav").stat().st_mode & 0o777) == "0o600"


def test_wearer_list_shows_the_profile_and_its_figures(enrolled, capsys):
    _, _, config = enrolled
    assert main(["wearer", "list", "--config", str(config)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("anna: ") and "held-back commands heard by the default engine" in out
    assert "embedding model generic" in out


def test_eval_speech_with_the_wearer_uses_the_profile(enrolled, tmp_path, capsys):
    _, _, config = enrolled
    rows = []
    for i, (text, intent) in enumerate((("robot stop", "stop"), ("robot sit down", "sit"),
                                        ("what time is it", "none"))):
        # Another rate than any take: never the enrollment audio.
        x = synthesize(Voice("flite", "kal16", speed_wpm=150), text, tmp_path)
        write_wav(tmp_path / f"{i}.wav", np.concatenate([np.zeros(8000, np.int16), x,
                                                         np.zeros(9600, np.int16)]))
        rows.append((f"{i}.wav", text, intent, "clean"))
    with (tmp_path / "manifest.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["wav", "transcript", "intent", "condition"])
        w.writerows(rows)
    assert main(["eval-speech", str(tmp_path / "manifest.csv"), "--wearer", "anna",
                 "--config", str(config)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("engine whisper (wearer anna's profile)")


def test_the_configured_wearer_runs_unless_an_engine_is_named(enrolled, tmp_path):
    from appliance.speech.pipeline import SpeechPipeline

    _, profiles, _ = enrolled
    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nengine = "embedding"\nprofiles_dir = "{profiles}"\n'
                      'wearer = "anna"\n')
    pipe = SpeechPipeline.from_config(config)
    assert pipe.engine == "embedding" and pipe.config.wearer == "anna"
    assert pipe.config.command_model_dir is not None
    assert pipe.config.command_model_dir.parent.parent == profiles.resolve()
    other = SpeechPipeline.from_config(config, engine="pocketsphinx")
    assert other.engine == "pocketsphinx" and other.config.wearer == ""


def test_with_the_default_whisper_engine_the_profiles_templates_run(enrolled, tmp_path,
                                                                   caplog):
    from appliance.speech.pipeline import SpeechPipeline

    _, profiles, _ = enrolled
    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{profiles}"\nwearer = "anna"\n')
    with caplog.at_level(logging.INFO, logger="appliance.speech.pipeline"):
        pipe = SpeechPipeline.from_config(config)
    assert pipe.engine == "whisper" and pipe.config.wearer == "anna"
    assert pipe.recognizer.templates is not None  # type: ignore[attr-defined]
    # Other voices' takes after the wearer's (docs/wearers.md).
    assert pipe.recognizer.voice_bank is not None  # type: ignore[attr-defined]
    assert any("takes as templates" in r.getMessage() for r in caplog.records)


def test_a_profile_without_templates_runs_the_generic_whisper_engine(enrolled, tmp_path,
                                                                    caplog):
    """A profile made before the templates existed: still valid for the embedding engine,
    and with whisper the generic model runs and the log says why."""
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.wearer_profile import PROFILE_FILE, load_profile
    from appliance.speech.wearer_templates import TEMPLATES_FILE

    _, profiles, _ = enrolled
    copy = tmp_path / "wearers"
    shutil.copytree(profiles, copy, symlinks=True)
    folder = load_profile(copy, "anna").path
    (folder / TEMPLATES_FILE).unlink()
    meta = json.loads((folder / PROFILE_FILE).read_text())
    del meta["files"][TEMPLATES_FILE]
    (folder / PROFILE_FILE).write_text(json.dumps(meta))
    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{copy}"\nwearer = "anna"\n')
    with caplog.at_level(logging.WARNING, logger="appliance.speech.pipeline"):
        pipe = SpeechPipeline.from_config(config)
    assert pipe.engine == "whisper" and pipe.config.wearer == ""
    assert pipe.recognizer.templates is None  # type: ignore[attr-defined]
    assert any("has no Whisper templates" in r.getMessage() for r in caplog.records)
    embedding = SpeechPipeline.from_config(config, engine="embedding", wearer="anna")
    assert embedding.config.wearer == "anna"


def test_a_damaged_profile_is_refused_and_the_generic_model_runs(enrolled, tmp_path, caplog,
                                                               capsys):
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.wearer_profile import load_profile

    _, profiles, _ = enrolled
    copy = tmp_path / "wearers"
    shutil.copytree(profiles, copy, symlinks=True)
    target = load_profile(copy, "anna").path
    (target / "model" / "command_model.json").write_text("{}")
    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{copy}"\nwearer = "anna"\n')
    with caplog.at_level(logging.WARNING, logger="appliance.speech.pipeline"):
        pipe = SpeechPipeline.from_config(config)
    assert pipe.engine == "whisper" and pipe.config.wearer == ""
    assert any("wearer profile refused" in r.getMessage() and "sha256" in r.getMessage()
               for r in caplog.records)
    write_wav(tmp_path / "quiet.wav", np.zeros(16000, np.int16))
    manifest = tmp_path / "m.csv"
    manifest.write_text("wav,transcript,intent\nquiet.wav,,none\n")
    assert main(["eval-speech", str(manifest), "--wearer", "anna", "--config",
                 str(config)]) == 2
    assert "does not match its sha256" in capsys.readouterr().err


def test_bad_names_and_missing_takes_are_one_line_errors(enrolled, tmp_path, capsys):
    _, _, config = enrolled
    assert main(["enroll", "--wearer", "../root", "--from-dir", str(tmp_path),
                 "--config", str(config)]) == 2
    assert "plain identifier" in capsys.readouterr().err
    (tmp_path / "manifest.csv").write_text("wav,key\n")  # no takes at all
    assert main(["enroll", "--wearer", "bob", "--from-dir", str(tmp_path), "--config",
                 str(config), "--no-leds"]) == 2
    err = capsys.readouterr().err
    assert "no usable take of" in err and "previous profile stays" in err
    assert not (Path(str(config)).parent / "wearers" / "bob").exists()


def test_delete_removes_the_profile(enrolled, capsys):
    _, profiles, config = enrolled
    assert main(["wearer", "delete", "anna", "--config", str(config)]) == 0
    assert not (profiles / "anna").exists()
    assert main(["wearer", "delete", "anna", "--config", str(config)]) == 2
