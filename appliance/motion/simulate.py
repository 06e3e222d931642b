"""Scripted simulation: controller + plant model, no hardware.

``exovoice simulate --script "0:stand 5:walk 15:speed_up 25:slow_down 35:stop 42:sit"``
applies each intent on the first tick at or after its time, runs the controller against the
plant model, and records one row per tick (see ``CSV_COLUMNS``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appliance.motion.config import MotionConfig
from appliance.motion.controller import MotionController
from appliance.motion.fsm import INTENTS
from appliance.motion.joints import JOINTS
from appliance.motion.plant import PlantModel

#: Units are in the names: lambda (the 0..1 start/stop ramp) and r (the amplitude scale, 1 =
#: the profile's amplitude) have none; theta is each joint oscillator's phase; q_des is the
#: planner's angle, q_cmd what passed the limits (and went on the bus), q_meas the plant's.
CSV_COLUMNS: tuple[str, ...] = (
    "t_s", "state", "intent", "intent_result", "lambda", "omega_rad_s", "r",
    *(f"{k}_{j}_{unit}" for j in JOINTS
      for k, unit in (("theta", "rad"), ("q_des", "deg"), ("q_cmd", "deg"), ("q_meas", "deg"))),
)


class ScriptError(ValueError):
    pass


def parse_script(text: str, duration_s: float | None = None) -> list[tuple[float, str]]:
    """``"0:stand 5:walk"`` -> [(0.0, "stand"), (5.0, "walk")].

    Refused, so that a typo never runs silently as another session: an empty script, a time
    that is not a finite number >= 0, items out of time order, and (given ``duration_s``)
    items at or after the end of the run. Items at the same time are applied in order.
    """
    events: list[tuple[float, str]] = []
    for token in text.replace(",", " ").split():
        time_text, sep, intent = token.partition(":")
        if not sep:
            raise ScriptError(f"script item {token!r} is not TIME:INTENT")
        try:
            t = float(time_text)
        except ValueError:
            raise ScriptError(f"script item {token!r}: time {time_text!r} is not a number"
                              ) from None
        if not math.isfinite(t):
            raise ScriptError(f"script item {token!r}: time {time_text!r} is not a finite "
                              "number of seconds")
        if t < 0:
            raise ScriptError(f"script item {token!r}: time must be >= 0 s")
        if intent not in INTENTS:
            raise ScriptError(f"script item {token!r}: unknown intent {intent!r} "
                              f"(one of {', '.join(INTENTS)})")
        if events and t < events[-1][0]:
            raise ScriptError(f"script item {token!r} comes after an item at "
                              f"{events[-1][0]:g} s: put the items in time order")
        if duration_s is not None and t >= duration_s:
            raise ScriptError(f"script item {token!r} is at or after the end of the run "
                              f"({duration_s:g} s): lengthen --duration or drop it")
        events.append((t, intent))
    if not events:
        raise ScriptError('the script is empty: give TIME:INTENT items, e.g. "0:stand 5:walk"')
    return events


def check_script_fits(script: list[tuple[float, str]], duration_s: float,
                      control_period_s: float) -> None:
    """Refuse a run too short to tick twice, and items after its last tick (they would never
    be applied: the run ticks at 0, dt, ..., (n - 1) dt with n = duration / dt)."""
    n = round(duration_s / control_period_s)
    if n < 2:
        raise ScriptError(f"--duration {duration_s:g}: shorter than two control periods "
                          f"({2 * control_period_s:g} s)")
    last_tick_s = (n - 1) * control_period_s
    for t, intent in script:
        if t > last_tick_s + 1e-9:
            raise ScriptError(f"script item '{t:g}:{intent}' comes after the last tick of the "
                              f"run ({last_tick_s:g} s): lengthen --duration or drop it")


@dataclass
class SimulationResult:
    t_s: np.ndarray
    state: list[str]
    intent: list[str]
    intent_result: list[str]
    lam: np.ndarray
    omega: np.ndarray
    r: np.ndarray
    theta: np.ndarray  # (n, 6)
    q_des_deg: np.ndarray
    q_cmd_deg: np.ndarray
    q_meas_deg: np.ndarray
    limiter_report: dict[str, object] = field(default_factory=dict)
    transitions: list[tuple[float, str, str]] = field(default_factory=list)
    #: (time applied, intent, outcome), one per script item (a tick may apply several).
    events: list[tuple[float, str, str]] = field(default_factory=list)


def simulate(config: MotionConfig, script: Iterable[tuple[float, str]], duration_s: float
             ) -> SimulationResult:
    dt = config.control_period_s
    n = round(duration_s / dt)
    ctl = MotionController(config)
    plant = PlantModel(config.plant, ctl.limiter.previous_deg)
    pending = list(script)
    res = SimulationResult(
        t_s=np.zeros(n), state=[""] * n, intent=[""] * n, intent_result=[""] * n,
        lam=np.zeros(n), omega=np.zeros(n), r=np.zeros(n), theta=np.zeros((n, 6)),
        q_des_deg=np.zeros((n, 6)), q_cmd_deg=np.zeros((n, 6)), q_meas_deg=np.zeros((n, 6)),
    )
    k_event = 0
    for i in range(n):
        t = i * dt
        applied: list[str] = []
        results: list[str] = []
        while k_event < len(pending) and pending[k_event][0] <= t + 1e-9:
            intent = pending[k_event][1]
            applied.append(intent)
            results.append(ctl.handle_intent(intent).as_text())
            res.events.append((t, intent, results[-1]))
            k_event += 1
        tick = ctl.step(plant.angle_deg, plant.velocity_deg_s)
        res.q_meas_deg[i] = plant.angle_deg  # what the controller saw this tick
        plant.step(tick.q_cmd_deg, dt)
        res.t_s[i] = t
        res.state[i] = tick.state
        res.intent[i] = ";".join(applied)
        res.intent_result[i] = ";".join(results)
        res.lam[i], res.omega[i], res.r[i] = tick.lam, tick.omega, tick.r
        res.theta[i] = tick.theta
        res.q_des_deg[i] = tick.q_des_deg
        res.q_cmd_deg[i] = tick.q_cmd_deg
    res.limiter_report = ctl.limiter.report()
    res.transitions = ctl.transitions_log
    return res


def write_csv(result: SimulationResult, path: str | Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for i in range(len(result.t_s)):
            row: list[object] = [
                f"{result.t_s[i]:.2f}", result.state[i], result.intent[i],
                result.intent_result[i], f"{result.lam[i]:.4f}", f"{result.omega[i]:.4f}",
                f"{result.r[i]:.4f}",
            ]
            for j in range(6):
                row += [f"{result.theta[i, j]:.4f}", f"{result.q_des_deg[i, j]:.3f}",
                        f"{result.q_cmd_deg[i, j]:.3f}", f"{result.q_meas_deg[i, j]:.3f}"]
            w.writerow(row)
