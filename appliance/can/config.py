"""The ``[can]`` table of ``config/exovoice.toml``: which bus, and how the H3 link behaves.

The accepted angles sent to the H3 (frames 75/80) are not configured here: they are derived
from ``[motion.limits]`` (rounded inwards to whole degrees, see ``accepted_angles_from_limits``)
so the exoskeleton's own clamp and the software limiter can never disagree about the fence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from appliance.can.h3_protocol import INT8_MAX, INT8_MIN, N_JOINTS
from appliance.settings import ConfigError, Section, load_toml

INTERFACES = ("socketcan", "virtual")


@dataclass(frozen=True)
class CanConfig:
    """Validated ``[can]`` settings. Times in seconds, voltage in volts."""

    interface: str = "socketcan"
    channel: str = "can0"
    #: Start-up: give up (and stay in hold) if no clean posture arrives within this time.
    startup_timeout_s: float = 2.0
    #: Start-up: consecutive clean bursts read before the posture counts as measured.
    startup_bursts: int = 3
    #: Start-up: the first position setpoint may differ from the measured angle by at most
    #: this (rounding to whole degrees plus the accepted-angle clamp); more is refused.
    max_start_offset_deg: float = 1.5
    #: While feedback is missing, re-send communication mode and accepted angles this often.
    recovery_resend_period_s: float = 0.1
    #: Report ``BatteryLow`` below this (LiFePO4 19.2 V nominal pack).
    battery_low_v: float = 17.0
    #: Simulator only: with position control on, no setpoint for this long -> hold.
    sim_setpoint_timeout_s: float = 0.05
    #: Simulator only: how fast a limp (control type 0) joint sags, deg/s.
    sim_limp_sag_deg_s: float = 15.0


def parse_can_config(table: Any, source: str | None = None) -> CanConfig:
    """Validate a ``[can]`` table (None or missing keys give the defaults)."""
    s = Section(table, "can", source)
    d = CanConfig()
    cfg = CanConfig(
        interface=s.string("interface", d.interface, choices=INTERFACES),
        channel=s.string("channel", d.channel),
        startup_timeout_s=s.number("startup_timeout_s", d.startup_timeout_s, min_value=0.05,
                                   max_value=30.0),
        startup_bursts=s.integer("startup_bursts", d.startup_bursts, min_value=1,
                                 max_value=100),
        max_start_offset_deg=s.number("max_start_offset_deg", d.max_start_offset_deg,
                                      min_value=0.5, max_value=5.0),
        recovery_resend_period_s=s.number("recovery_resend_period_s",
                                          d.recovery_resend_period_s, min_value=0.01,
                                          max_value=5.0),
        battery_low_v=s.number("battery_low_v", d.battery_low_v, min_value=0.0,
                               max_value=25.5),
        sim_setpoint_timeout_s=s.number("sim_setpoint_timeout_s", d.sim_setpoint_timeout_s,
                                        min_value=0.011, max_value=1.0),
        sim_limp_sag_deg_s=s.number("sim_limp_sag_deg_s", d.sim_limp_sag_deg_s,
                                    min_value=0.0, max_value=200.0),
    )
    if not cfg.channel or len(cfg.channel) > 64 or not cfg.channel.isprintable():
        raise s.error("channel", "must be a short printable interface name")
    s.reject_unknown()
    return cfg


def load_can_config(path: str | Path | None = None) -> CanConfig:
    """Read ``[can]`` from the given file (None = the shipped configuration)."""
    from appliance.motion.config import default_config_path

    cfg_path = Path(path) if path is not None else default_config_path()
    data = load_toml(cfg_path)
    return parse_can_config(data.get("can"), str(cfg_path))


def accepted_angles_from_limits(
    min_angle_deg: npt.ArrayLike, max_angle_deg: npt.ArrayLike
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Whole-degree accepted angles for frames 75/80 from the motion limits, rounded inwards.

    Inwards (ceil of the minimum, floor of the maximum) so the H3's clamp never admits an
    angle the software limiter refuses.
    """
    lo = np.asarray(min_angle_deg, dtype=float).reshape(-1)
    hi = np.asarray(max_angle_deg, dtype=float).reshape(-1)
    if lo.size != N_JOINTS or hi.size != N_JOINTS:
        raise ConfigError("motion.limits", f"need {N_JOINTS} joint limits")
    lo_i = tuple(math.ceil(v - 1e-9) for v in lo)
    hi_i = tuple(math.floor(v + 1e-9) for v in hi)
    for j in range(N_JOINTS):
        if not (INT8_MIN <= lo_i[j] <= hi_i[j] <= INT8_MAX):
            raise ConfigError("motion.limits",
                              f"joint {j}: no whole degree inside [{lo[j]:g}, {hi[j]:g}]")
    return lo_i, hi_i
