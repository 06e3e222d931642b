"""Motion configuration: Table 1 (CPG), Table 2 (trajectory profile), limits, plant.

Loaded from the ``[motion]`` tables of ``config/exovoice.toml`` and a trajectory profile file
(``config/profiles/<name>.toml`` or any path, so a clinician can add a personalised profile).
Everything is validated at load: a bad value raises ``ConfigError`` naming the key. The
profile is also checked against the limits here, so that a profile that would need clamping
is refused before it can move anyone (see ``appliance.motion.trajectories.check_profile``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appliance.motion.joints import JOINT_TYPES, TYPE_OF_JOINT
from appliance.settings import ConfigError, Section, load_toml

REPO_CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
SYSTEM_CONFIG_DIR = Path("/etc/exovoice")


def default_config_path() -> Path:
    """The shipped config: the checkout's ``config/``, else the installed ``/etc/exovoice``."""
    for base in (REPO_CONFIG_DIR, SYSTEM_CONFIG_DIR):
        candidate = base / "exovoice.toml"
        if candidate.exists():
            return candidate
    return REPO_CONFIG_DIR / "exovoice.toml"


@dataclass(frozen=True)
class FourierSeries:
    """``a0 + sum_k a_k cos(k x) + b_k sin(k x)``, degrees; len(a) == len(b) + 1."""

    a: tuple[float, ...]
    b: tuple[float, ...]

    @property
    def n_terms(self) -> int:
        return len(self.b)


@dataclass(frozen=True)
class WalkJoint:
    series: FourierSeries
    gain: float = 1.0
    offset_deg: float = 0.0


@dataclass(frozen=True)
class SitStandJoint:
    series: FourierSeries
    #: sitting angle after eq. (7); None = the series' own range (the paper's eq. 7 exactly)
    sit_angle_deg: float | None = None


@dataclass(frozen=True)
class TrajectoryProfile:
    name: str
    description: str
    walk: dict[str, WalkJoint]  # keyed by joint type: hip, knee, ankle
    sit_stand: dict[str, SitStandJoint]
    source: str = ""


@dataclass(frozen=True)
class CpgConfig:
    coupling: float = 0.1
    phase_offset_between_legs_rad: float = math.pi
    omega0_rad_s: float = math.pi / 2
    amplitude0: float = 1.0
    theta_right0_rad: float = 2.0
    theta_left0_rad: float = 2.0 + math.pi
    c_theta_rad_s: float = 0.25
    c_r: float = 0.05
    beta_omega: float = 10 * math.pi
    beta_r: float = 10 * math.pi
    ramp_period_s: float = 2.0
    omega_min_rad_s: float = 1.0
    omega_max_rad_s: float = 2.1
    amplitude_min: float = 0.9
    amplitude_max: float = 1.1


@dataclass(frozen=True)
class JointLimits:
    """Per-joint arrays in JOINTS order."""

    min_angle_deg: np.ndarray
    max_angle_deg: np.ndarray
    max_velocity_deg_s: np.ndarray
    max_step_deg: float


@dataclass(frozen=True)
class PlantConfig:
    time_constant_s: float = 0.05
    max_velocity_deg_s: float = 250.0
    max_acceleration_deg_s2: float = 2000.0


@dataclass(frozen=True)
class MotionConfig:
    control_period_s: float
    initial_state: str
    profile: TrajectoryProfile
    sit_stand_duration_s: float
    settle_timeout_s: float
    posture_tolerance_deg: float
    settle_velocity_deg_s: float
    infer_tolerance_deg: float
    max_tracking_error_deg: float
    tracking_error_time_s: float
    cpg: CpgConfig
    limits: JointLimits
    plant: PlantConfig = field(default_factory=PlantConfig)
    source: str = ""


def _series(sec: Section) -> FourierSeries:
    a = sec.numbers("a", min_length=1)
    b = sec.numbers("b")
    if len(a) != len(b) + 1:
        raise sec.error("b", f"must have one entry fewer than a ({len(a) - 1}), got {len(b)}")
    if len(b) > 12:
        raise sec.error("b", "at most 12 harmonics")
    return FourierSeries(tuple(a), tuple(b))


def profile_dirs(config_dir: Path | None = None) -> list[Path]:
    """Where a profile name is looked up, in order: ``profiles/`` beside the config in use
    (a clinician's own profiles win), then the shipped ones (checkout, then /etc/exovoice),
    so a config copied to another folder still finds the shipped profiles."""
    dirs: list[Path] = []
    for base in (config_dir, REPO_CONFIG_DIR, SYSTEM_CONFIG_DIR):
        if base is not None and (base / "profiles") not in dirs:
            dirs.append(base / "profiles")
    return dirs


def available_profiles(config_dir: Path | None = None) -> list[str]:
    """The profile names the lookup can find (for help texts and error messages)."""
    names = {p.stem for d in profile_dirs(config_dir) if d.is_dir() for p in d.glob("*.toml")}
    return sorted(names)


def find_profile(name: str, config_dir: Path | None = None) -> Path:
    """The file of profile ``name``; a ConfigError says where it looked and what exists."""
    if not name or "/" in name or name.startswith("."):
        raise ConfigError("motion.profile", f"{name!r} is not a profile name (give a name "
                          "such as h3_default, or a path ending in .toml)")
    dirs = profile_dirs(config_dir)
    for d in dirs:
        candidate = d / f"{name}.toml"
        if candidate.is_file():
            return candidate
    known = available_profiles(config_dir)
    raise ConfigError("motion.profile", f"no profile named {name!r}; looked in "
                      + ", ".join(str(d) for d in dirs)
                      + (f" (found: {', '.join(known)})" if known else " (found none)"))


def load_profile(name_or_path: str, config_dir: Path | None = None) -> TrajectoryProfile:
    """Load a trajectory profile by name (see ``profile_dirs``) or by path to a .toml file."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = find_profile(name_or_path, config_dir)
    data = load_toml(path)
    root = Section(data, "", str(path))
    name = root.string("name")
    description = root.string("description", "")
    walk_sec, ss_sec = root.section("walk"), root.section("sit_stand")
    walk: dict[str, WalkJoint] = {}
    sit_stand: dict[str, SitStandJoint] = {}
    for jt in JOINT_TYPES:
        w = walk_sec.section(jt)
        walk[jt] = WalkJoint(
            _series(w),
            gain=w.number("gain", 1.0, min_value=0.0, max_value=2.0),
            offset_deg=w.number("offset_deg", 0.0, min_value=-30.0, max_value=30.0),
        )
        w.reject_unknown()
        s = ss_sec.section(jt)
        sit_angle = s.raw("sit_angle_deg")
        sit_stand[jt] = SitStandJoint(
            _series(s),
            sit_angle_deg=None if sit_angle is None else s.number(
                "sit_angle_deg", min_value=-30.0, max_value=120.0),
        )
        s.reject_unknown()
    walk_sec.reject_unknown()
    ss_sec.reject_unknown()
    root.reject_unknown()
    return TrajectoryProfile(name, description, walk, sit_stand, str(path))


def _cpg(sec: Section) -> CpgConfig:
    d = CpgConfig()
    cfg = CpgConfig(
        coupling=sec.number("coupling", d.coupling, min_value=0.0, max_value=5.0),
        # walking needs the legs in antiphase: pi, within a small band for tuning
        phase_offset_between_legs_rad=sec.number(
            "phase_offset_between_legs_rad", d.phase_offset_between_legs_rad,
            min_value=math.pi - 0.35, max_value=math.pi + 0.35),
        omega0_rad_s=sec.positive("omega0_rad_s", d.omega0_rad_s),
        amplitude0=sec.positive("amplitude0", d.amplitude0),
        theta_right0_rad=sec.number("theta_right0_rad", d.theta_right0_rad,
                                    min_value=-10.0, max_value=10.0),
        theta_left0_rad=sec.number("theta_left0_rad", d.theta_left0_rad,
                                   min_value=-10.0, max_value=10.0),
        c_theta_rad_s=sec.number("c_theta_rad_s", d.c_theta_rad_s, min_value=0.01,
                                 max_value=1.0),
        c_r=sec.number("c_r", d.c_r, min_value=0.0, max_value=0.5),
        beta_omega=sec.number("beta_omega", d.beta_omega, min_value=1.0, max_value=100.0),
        beta_r=sec.number("beta_r", d.beta_r, min_value=1.0, max_value=100.0),
        ramp_period_s=sec.number("ramp_period_s", d.ramp_period_s, min_value=0.5,
                                 max_value=10.0),
        omega_min_rad_s=sec.positive("omega_min_rad_s", d.omega_min_rad_s),
        omega_max_rad_s=sec.positive("omega_max_rad_s", d.omega_max_rad_s,
                                   max_value=2 * math.pi),
        amplitude_min=sec.positive("amplitude_min", d.amplitude_min),
        amplitude_max=sec.positive("amplitude_max", d.amplitude_max, max_value=1.5),
    )
    sec.reject_unknown()
    start_offset = cfg.theta_left0_rad - cfg.theta_right0_rad - cfg.phase_offset_between_legs_rad
    if abs(math.atan2(math.sin(start_offset), math.cos(start_offset))) > 0.05:
        # starting off the commanded offset starts the walk far from the attractor (at worst
        # on the unstable equilibrium, legs in phase)
        raise sec.error("theta_left0_rad", "theta_left0_rad - theta_right0_rad must equal "
                        "phase_offset_between_legs_rad")
    if cfg.omega_min_rad_s > cfg.omega_max_rad_s:
        raise sec.error("omega_min_rad_s", "must not exceed omega_max_rad_s")
    if not cfg.omega_min_rad_s <= cfg.omega0_rad_s <= cfg.omega_max_rad_s:
        raise sec.error("omega0_rad_s", "must lie within [omega_min_rad_s, omega_max_rad_s]")
    if cfg.amplitude_min > cfg.amplitude_max:
        raise sec.error("amplitude_min", "must not exceed amplitude_max")
    if not cfg.amplitude_min <= cfg.amplitude0 <= cfg.amplitude_max:
        raise sec.error("amplitude0", "must lie within [amplitude_min, amplitude_max]")
    return cfg


# The H3 accepts signed 8-bit degrees and its mechanical range ends near these values: no
# configuration may ask for more than the device can physically do.
_HARD_RANGE_DEG = {"hip": (-30.0, 105.0), "knee": (0.0, 105.0), "ankle": (-30.0, 30.0)}


def _limits(sec: Section, dt_s: float) -> JointLimits:
    per_type: dict[str, tuple[float, float, float]] = {}
    for jt in JOINT_TYPES:
        js = sec.section(jt)
        lo_hard, hi_hard = _HARD_RANGE_DEG[jt]
        lo = js.number("min_angle_deg", min_value=lo_hard, max_value=hi_hard)
        hi = js.number("max_angle_deg", min_value=lo_hard, max_value=hi_hard)
        if lo >= hi:
            raise js.error("min_angle_deg", "must be below max_angle_deg")
        v = js.number("max_velocity_deg_s", min_value=0.0, max_value=400.0, exclusive_min=True)
        js.reject_unknown()
        per_type[jt] = (lo, hi, v)
    step = sec.number("max_step_deg", min_value=0.0, max_value=5.0, exclusive_min=True)
    sec.reject_unknown()
    return JointLimits(
        min_angle_deg=np.array([per_type[t][0] for t in TYPE_OF_JOINT]),
        max_angle_deg=np.array([per_type[t][1] for t in TYPE_OF_JOINT]),
        max_velocity_deg_s=np.array([per_type[t][2] for t in TYPE_OF_JOINT]),
        max_step_deg=step,
    )


def _plant(sec: Section) -> PlantConfig:
    d = PlantConfig()
    cfg = PlantConfig(
        time_constant_s=sec.positive("time_constant_s", d.time_constant_s, max_value=1.0),
        max_velocity_deg_s=sec.positive("max_velocity_deg_s", d.max_velocity_deg_s),
        max_acceleration_deg_s2=sec.positive("max_acceleration_deg_s2",
                                           d.max_acceleration_deg_s2),
    )
    sec.reject_unknown()
    return cfg


def load_motion_config(path: str | Path | None = None, *, profile: str | None = None,
                       check: bool = True) -> MotionConfig:
    """Load and validate the ``[motion]`` tables; ``profile`` overrides ``motion.profile``.

    With ``check`` (the default) the profile is verified against the limits at every allowed
    speed (``trajectories.check_profile``); a profile that would be clamped is refused.
    """
    cfg_path = Path(path) if path is not None else default_config_path()
    data = load_toml(cfg_path)
    root = Section(data, "", str(cfg_path))
    m = root.section("motion")
    dt = m.number("control_period_s", 0.01, min_value=0.001, max_value=0.02)
    profile_name = profile or m.string("profile", "h3_default")
    if profile is not None:
        m.raw("profile")
    try:
        prof = load_profile(profile_name, cfg_path.parent)
    except ConfigError as exc:
        if exc.key == "motion.profile" and exc.source is None:  # name this config's file
            raise ConfigError(exc.key, exc.detail, str(cfg_path)) from None
        raise
    cfg = MotionConfig(
        control_period_s=dt,
        initial_state=m.string("initial_state", "sit", choices=("sit", "stand")),
        profile=prof,
        sit_stand_duration_s=m.number("sit_stand_duration_s", 2.0, min_value=1.0,
                                      max_value=10.0),
        settle_timeout_s=m.number("settle_timeout_s", 2.0, min_value=0.1, max_value=10.0),
        posture_tolerance_deg=m.number("posture_tolerance_deg", 3.0, min_value=0.5,
                                       max_value=10.0),
        settle_velocity_deg_s=m.number("settle_velocity_deg_s", 10.0, min_value=0.5,
                                       max_value=50.0),
        infer_tolerance_deg=m.number("infer_tolerance_deg", 8.0, min_value=1.0,
                                     max_value=20.0),
        max_tracking_error_deg=m.number("max_tracking_error_deg", 20.0, min_value=2.0,
                                        max_value=30.0),
        tracking_error_time_s=m.number("tracking_error_time_s", 0.5, min_value=0.05,
                                       max_value=5.0),
        cpg=_cpg(m.section("cpg")),
        limits=_limits(m.section("limits"), dt),
        plant=_plant(m.section("plant")),
        source=str(cfg_path),
    )
    m.reject_unknown()
    if check:
        from appliance.motion.trajectories import check_profile

        problem = check_profile(cfg)
        if problem:
            raise ConfigError("motion.profile", f"profile {prof.name!r}: {problem}",
                              prof.source)
    return cfg
