"""The outcome set, the phrase list that names them, and check-config's refusals."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from appliance.config_check import check_config
from appliance.feedback.outcomes import OUTCOMES, REFUSAL_CODES, WAKE, intent_outcome
from appliance.feedback.prompt_list import default_prompts_path, load_prompt_list
from appliance.motion.config import load_motion_config
from appliance.motion.controller import MotionController
from appliance.motion.fsm import INTENTS, STATES, refusal
from appliance.settings import ConfigError

REPO = Path(__file__).resolve().parents[2]


def test_every_refusal_of_the_state_machine_has_a_known_code() -> None:
    for state in STATES:
        for intent in INTENTS:
            for latched in (False, True):
                r = refusal(state, intent, latched=latched)
                if r is not None:
                    assert r.code in REFUSAL_CODES, (state, intent, r)
                    assert f"refused.{r.code}" in OUTCOMES


def test_controller_decisions_map_to_outcomes_with_a_phrase() -> None:
    """Every intent in the two resting postures, and a speed change past the safe range,
    gives an outcome the shipped phrase list speaks."""
    phrases = load_prompt_list().language("en").phrases
    cfg = load_motion_config(None)
    seen = set()
    template = MotionController(cfg)
    for posture in (template.sit_posture_deg, template.stand_posture_deg):
        for intent in INTENTS:
            ctl = MotionController(cfg, np.array(posture))
            result = ctl.handle_intent(intent)
            outcome = intent_outcome(intent, result.accepted, result.code)
            assert outcome in phrases, (ctl.state, intent, result)
            seen.add(outcome)
    assert "refused.already_sitting" in seen and "accepted.stand" in seen
    assert intent_outcome("walk", False, "no such code") == "refused.unknown_intent"


def test_shipped_phrase_list_is_complete_and_packaged_copy_identical() -> None:
    lang = load_prompt_list().language("en")
    assert set(lang.phrases) == OUTCOMES - {WAKE}
    assert default_prompts_path() == REPO / "config" / "prompts.toml"
    packaged = REPO / "appliance" / "feedback" / "data" / "prompts.toml"
    assert packaged.read_bytes() == (REPO / "config" / "prompts.toml").read_bytes()


def _config_with_prompts(tmp_path: Path, edit: str, replace: str = "") -> Path:
    """A copy of the shipped config whose [feedback] names an edited copy of the list."""
    text = (REPO / "config" / "prompts.toml").read_text()
    if replace:
        assert replace in text
        text = text.replace(replace, edit)
    else:
        text += edit
    (tmp_path / "prompts.toml").write_text(text)
    cfg = (REPO / "config" / "exovoice.toml").read_text().replace(
        'prompts_path = ""', 'prompts_path = "prompts.toml"')
    (tmp_path / "exovoice.toml").write_text(cfg)
    shutil.copytree(REPO / "config" / "profiles", tmp_path / "profiles")
    return tmp_path / "exovoice.toml"


@pytest.mark.parametrize(("edit", "replace", "key", "message"), [
    ('"accepted.fly" = "flying"\n', "", "en.phrases.accepted.fly", "no such outcome"),
    ('"accepted.walk" = "robot walking"', '"accepted.walk" = "walking"', "accepted.walk",
     "wake word"),
    ('"accepted.walk" = "walk <b>now</b>"', '"accepted.walk" = "walking"', "accepted.walk",
     "plain words"),
    ('"accepted.walk" = "one two three four five six seven"', '"accepted.walk" = "walking"',
     "accepted.walk", "at most 6"),
    ('', '"accepted.walk" = "walking"\n', "accepted.walk", "no phrase for this outcome"),
    ('"wake" = "ding"\n', "", "en.phrases.wake", "earcon"),
])
def test_check_config_refuses_a_bad_prompt_list(tmp_path: Path, edit: str, replace: str,
                                                key: str, message: str) -> None:
    result = check_config(_config_with_prompts(tmp_path, edit, replace))
    assert not result.ok
    assert key in result.message and message in result.message, result.message


def test_check_config_accepts_the_copied_list_and_refuses_an_unknown_language(
        tmp_path: Path) -> None:
    path = _config_with_prompts(tmp_path, "")
    assert check_config(path).ok, check_config(path).message
    path.write_text(path.read_text().replace('language = "en"', 'language = "fr"'))
    result = check_config(path)
    assert not result.ok and "feedback.language" in result.message and "'fr'" in result.message


def test_prompt_list_errors_are_config_errors(tmp_path: Path) -> None:
    p = tmp_path / "p.toml"
    p.write_text("[en]\nespeak_voice = 'en-us; rm -rf /'\n")
    with pytest.raises(ConfigError, match="espeak_voice"):
        load_prompt_list(p)
    p.write_text("not toml [")
    with pytest.raises(ConfigError, match="syntax"):
        load_prompt_list(p)
