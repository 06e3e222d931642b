"""The paper-style figure of a session, readable at a glance.

Per joint, desired and measured angle over time; behind them a coloured band per FSM state;
above them a strip with every intent at its time (accepted in black, refused in red with a
cross); below them the CPG's frequency omega and amplitude scale r, where the speed changes
show. Used by ``exovoice simulate --plot``, ``exovoice plot`` and the demo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from appliance.motion.joints import JOINTS

if TYPE_CHECKING:  # numpy and matplotlib load only when a figure is drawn: the CLI stays quick
    import numpy as np

#: File types the figure can be written as (matplotlib's Agg and vector back ends).
PLOT_SUFFIXES: tuple[str, ...] = (".png", ".svg", ".pdf")

_TITLES = {"rh": "right hip", "rk": "right knee", "ra": "right ankle",
           "lh": "left hip", "lk": "left knee", "la": "left ankle"}
# One light colour per state; "held" (motor stopped after a fault or e-stop) stands out.
_STATE_COLOURS = {
    "sit": "#e8e8e8", "standing_up": "#cfe3f7", "stand": "#d9f2d9", "sitting_down": "#f7e3cf",
    "initiation": "#fff2b3", "walk": "#ffe08a", "completion": "#efdca0", "held": "#f4b6b6",
}


@dataclass(frozen=True)
class PlotEvent:
    """A labelled instant: an intent and whether it was accepted, or a safety event."""

    t_s: float
    label: str
    refused: bool = False


def state_segments(t_s: np.ndarray, states: Sequence[str]) -> list[tuple[float, float, str]]:
    """Runs of equal state as (start_s, end_s, state); the last run ends at the last tick."""
    segments: list[tuple[float, float, str]] = []
    if len(states) == 0:
        return segments
    start = 0
    for i in range(1, len(states) + 1):
        if i == len(states) or states[i] != states[start]:
            end = float(t_s[i]) if i < len(states) else float(t_s[-1])
            segments.append((float(t_s[start]), end, states[start]))
            start = i
    return segments


def _label_strip(ax: Any, segments: list[tuple[float, float, str]],
                 events: Sequence[PlotEvent], t0: float, t1: float) -> None:
    """State names in their bands, intents at their times: never over a curve, and staggered
    on three rows so that commands close together stay readable. (``ax``: a matplotlib
    Axes, untyped because matplotlib is imported only when a figure is drawn.)"""
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.tick_params(labelbottom=False)
    for start, end, state in segments:
        if end - start > 0.08 * (t1 - t0):
            ax.text((start + end) / 2, 0.08, state, ha="center", va="bottom", fontsize=7,
                    color="0.35")
    row_free_s = [t0 - 1.0] * 3  # labels go on the first of three rows where they fit
    char_s = 0.0137 * (t1 - t0)  # about one character of 8 pt text on a column's width
    for ev in sorted(events, key=lambda e: e.t_s):
        text = f"{ev.label} \u2717 refused" if ev.refused else ev.label
        width_s = (len(text) + 1) * char_s
        near_right = ev.t_s + width_s > t1  # keep the label inside the figure
        left_s = ev.t_s - width_s if near_right else ev.t_s
        row = next((k for k, free in enumerate(row_free_s) if free <= left_s),
                   min(range(3), key=row_free_s.__getitem__))
        row_free_s[row] = left_s + width_s
        ax.text(ev.t_s, 0.95 - 0.27 * row, text, ha="right" if near_right else "left",
                va="top", fontsize=8, color="tab:red" if ev.refused else "black",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1})


def plot_run(t_s: np.ndarray, q_desired_deg: np.ndarray, q_measured_deg: np.ndarray,
             events: Sequence[PlotEvent], path: str | Path, title: str = "", *,
             states: Sequence[str] | None = None, omega_rad_s: np.ndarray | None = None,
             r: np.ndarray | None = None, desired_label: str = "desired") -> None:
    """Write the figure to ``path`` (one of PLOT_SUFFIXES)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    speed = omega_rad_s is not None and r is not None
    heights = [0.9, 2, 2, 2] + ([1.3] if speed else [])
    fig = plt.figure(figsize=(13, 10 if speed else 8.6))
    grid = fig.add_gridspec(len(heights), 2, height_ratios=heights, hspace=0.35, wspace=0.12)
    # One strip per column, so an intent's label sits exactly above its line in that column.
    strips = [fig.add_subplot(grid[0, col]) for col in range(2)]
    joint_axes = [[fig.add_subplot(grid[1 + row, col]) for col in range(2)] for row in range(3)]
    speed_axes = [fig.add_subplot(grid[4, col]) for col in range(2)] if speed else []
    all_axes = [*strips, *(ax for row in joint_axes for ax in row), *speed_axes]
    t0, t1 = float(t_s[0]), float(t_s[-1]) if len(t_s) > 1 else float(t_s[0]) + 1.0
    for ax in all_axes:
        ax.set_xlim(t0, t1)
    for ax in all_axes[1:]:
        ax.sharex(strips[0])

    segments = state_segments(t_s, states) if states is not None else []
    for ax in all_axes:
        for start, end, state in segments:
            ax.axvspan(start, end, color=_STATE_COLOURS.get(state, "#f0f0f0"), lw=0, zorder=0)
        for ev in events:
            ax.axvline(ev.t_s, color="tab:red" if ev.refused else "0.3", lw=0.8,
                       ls="--" if ev.refused else ":", zorder=1)

    for strip in strips:
        _label_strip(strip, segments, events, t0, t1)
    strips[0].set_title("intents (black: accepted, red: refused) and motion states",
                        fontsize=9, loc="left")

    order = [("rh", 0, 0), ("rk", 1, 0), ("ra", 2, 0), ("lh", 0, 1), ("lk", 1, 1),
             ("la", 2, 1)]
    for name, row, col in order:
        j = JOINTS.index(name)
        ax = joint_axes[row][col]
        ax.plot(t_s, q_desired_deg[:, j], color="tab:blue", lw=1.2, label=desired_label,
                zorder=2)
        ax.plot(t_s, q_measured_deg[:, j], color="tab:red", lw=1.0, ls="--", label="measured",
                zorder=3)
        ax.axhline(0.0, color="0.5", lw=0.6, zorder=1)
        ax.set_title(_TITLES[name], fontsize=10)
        if col == 0:
            ax.set_ylabel("angle (deg)")
        ax.grid(alpha=0.3)
        if row < 2 or speed:
            ax.tick_params(labelbottom=False)
    joint_axes[0][0].legend(loc="upper left", fontsize=8)

    if speed:
        assert omega_rad_s is not None and r is not None
        speed_axes[0].plot(t_s, omega_rad_s, color="tab:purple", lw=1.2)
        speed_axes[0].set_ylabel("omega (rad/s)")
        speed_axes[0].set_title("CPG frequency omega", fontsize=10)
        speed_axes[1].plot(t_s, r, color="tab:green", lw=1.2)
        speed_axes[1].set_ylabel("r (amplitude scale)")
        speed_axes[1].set_title("CPG amplitude r", fontsize=10)
        for ax in speed_axes:
            ax.grid(alpha=0.3)
    for ax in (speed_axes or joint_axes[2]):
        ax.set_xlabel("time (s)")

    handles = [Patch(color=_STATE_COLOURS[s], label=s) for s in _STATE_COLOURS
               if any(seg[2] == s for seg in segments)]
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
                   frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(title or "exovoice session", fontsize=12)
    fig.text(0.5, 0.955, "angles in the H3 convention: 0 deg = upright standing, flexion "
             "positive", ha="center", fontsize=8, color="0.3")
    fig.subplots_adjust(left=0.06, right=0.98, top=0.91, bottom=0.09 if handles else 0.06)
    fig.savefig(path, dpi=110)
    plt.close(fig)
