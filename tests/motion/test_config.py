"""The paper's tables come from config, unchanged; bad config is refused by key."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from appliance.motion.config import REPO_CONFIG_DIR, load_motion_config, load_profile
from appliance.settings import ConfigError

# Table 2 as printed in the paper (a0..a6, b1..b6; n/a terms absent).
PAPER_TABLE2 = {
    ("sit_stand", "hip"): ([105.40, -1.52, 1.29, 0.42, 0.36, -0.04, -0.12],
                           [-3.86, 2.92, 0.24, -0.49, -0.28, 0.01]),
    ("sit_stand", "knee"): ([140.20, -38.30, -1.75, 0.55, 1.32, 0.14],
                            [-29.22, 8.39, 4.14, 0.15, -0.39]),
    ("sit_stand", "ankle"): ([49.59, 22.01, -1.31, 0.28, -0.07, 0.15],
                             [35.11, -11.48, -4.05, -0.16, 0.40]),
    ("walk", "hip"): ([40.69, 23.22, -4.49, 0.40, 0.70, 1.08, -0.27],
                      [-8.65, 3.34, 1.39, 0.80, 0.34, 0.07]),
    ("walk", "knee"): ([25.70, -3.83, -8.54, 1.91, 1.09, 2.05, -0.31],
                       [-19.28, 17.93, 3.77, 1.50, 0.58, -0.90]),
    ("walk", "ankle"): ([-0.99, 5.29, -8.58, -0.48, 1.69, -0.04, 1.30],
                        [3.61, -5.95, 5.92, -2.12, 1.02, -0.72]),
}


@pytest.mark.parametrize("profile_name", ["paper_table2", "h3_default"])
def test_profiles_carry_table2_verbatim(profile_name: str) -> None:
    prof = load_profile(profile_name)
    for (kind, joint), (a, b) in PAPER_TABLE2.items():
        series = getattr(prof, kind)[joint].series
        assert list(series.a) == a, (kind, joint)
        assert list(series.b) == b, (kind, joint)


def test_table1_defaults(cfg) -> None:
    c = cfg.cpg
    assert c.coupling == 0.1
    assert c.phase_offset_between_legs_rad == pytest.approx(math.pi)
    assert c.omega0_rad_s == pytest.approx(math.pi / 2)
    assert c.amplitude0 == 1.0
    assert c.theta_right0_rad == 2.0
    assert c.theta_left0_rad == pytest.approx(2 + math.pi)
    assert c.beta_omega == pytest.approx(10 * math.pi)
    assert c.beta_r == pytest.approx(10 * math.pi)
    assert c.ramp_period_s == 2.0
    assert cfg.sit_stand_duration_s == 2.0
    # the two constants the paper gives unsafe values for are replaced (docs/motion.md)
    assert c.c_theta_rad_s < 2.0 and c.c_r < 2.5


def test_h3_limits_default(cfg) -> None:
    assert cfg.limits.min_angle_deg.tolist() == [-25, 0, -25, -25, 0, -25]
    assert cfg.limits.max_angle_deg.tolist() == [100, 100, 25, 100, 100, 25]


def test_paper_profile_is_refused_as_active_profile() -> None:
    with pytest.raises(ConfigError) as err:
        load_motion_config(profile="paper_table2")
    assert "motion.profile" in str(err.value)


def _copy_config(tmp_path: Path, old: str, new: str) -> Path:
    shutil.copytree(REPO_CONFIG_DIR / "profiles", tmp_path / "profiles")
    text = (REPO_CONFIG_DIR / "exovoice.toml").read_text()
    assert old in text
    path = tmp_path / "exovoice.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("c_theta_rad_s = 0.25", "c_theta_rad_s = -1", "motion.cpg.c_theta_rad_s"),
        ("c_r = 0.05", 'c_r = "fast"', "motion.cpg.c_r"),
        ('initial_state = "sit"', 'initial_state = "lying"', "motion.initial_state"),
        ("max_step_deg = 2.0", "max_step_deg = 2.0\nmax_stepp = 1", "motion.limits.max_stepp"),
        ("min_angle_deg = -25.0", "min_angle_deg = -90.0", "motion.limits.hip.min_angle_deg"),
        ("omega_max_rad_s = 2.1", "omega_max_rad_s = 0.5", "motion.cpg.omega_min_rad_s"),
        ('profile = "h3_default"', 'profile = "nobody"', "motion.profile"),
        ("amplitude_max = 1.1", "amplitude_max = 1.4", "motion.profile"),
    ],
)
def test_bad_values_name_the_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = _copy_config(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_motion_config(path)
    assert key in str(err.value)


def test_toml_syntax_error_is_config_error(tmp_path: Path) -> None:
    path = _copy_config(tmp_path, "[motion.cpg]", "[motion.cpg")
    with pytest.raises(ConfigError, match="syntax"):
        load_motion_config(path)


def test_user_profile_file(tmp_path: Path) -> None:
    """A clinician's personalised profile: a copy with a lower sitting hip angle."""
    src = (REPO_CONFIG_DIR / "profiles" / "h3_default.toml").read_text()
    mine = tmp_path / "wearer.toml"
    mine.write_text(src.replace('name = "h3_default"', 'name = "wearer"')
                    .replace("sit_angle_deg = 85.0", "sit_angle_deg = 80.0"))
    cfg = load_motion_config(profile=str(mine))
    assert cfg.profile.name == "wearer"
    assert cfg.profile.sit_stand["hip"].sit_angle_deg == 80.0


def test_binary_config_file_is_config_error(tmp_path: Path) -> None:
    bad = tmp_path / "exovoice.toml"
    bad.write_bytes(b"\xff\xfe[motion]\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_motion_config(bad)
