"""The paper-style figure: per joint, desired and measured angle over time, with vertical
lines labelled by the intents. Used by ``exovoice simulate --plot`` and ``exovoice plot``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from appliance.motion.joints import JOINTS

_TITLES = {"rh": "right hip", "rk": "right knee", "ra": "right ankle",
           "lh": "left hip", "lk": "left knee", "la": "left ankle"}


def plot_run(t_s: np.ndarray, q_desired_deg: np.ndarray, q_measured_deg: np.ndarray,
             events: Sequence[tuple[float, str]], path: str | Path, title: str = "") -> None:
    """Write a PNG; ``events`` are (time, label) pairs drawn as labelled vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex=True)
    order = [("rh", 0, 0), ("rk", 1, 0), ("ra", 2, 0), ("lh", 0, 1), ("lk", 1, 1),
             ("la", 2, 1)]
    for name, row, col in order:
        j = JOINTS.index(name)
        ax = axes[row][col]
        ax.plot(t_s, q_desired_deg[:, j], color="tab:blue", lw=1.2, label="desired")
        ax.plot(t_s, q_measured_deg[:, j], color="tab:red", lw=1.0, ls="--", label="measured")
        ax.set_title(_TITLES[name], fontsize=10)
        ax.set_ylabel("angle (deg)")
        ax.grid(alpha=0.3)
        ymax = ax.get_ylim()[1]
        for t_event, label in events:
            ax.axvline(t_event, color="0.4", lw=0.8, ls=":")
            if row == 0:
                ax.text(t_event, ymax, f" {label}", rotation=90, va="top", ha="left",
                        fontsize=7, color="0.25")
    for ax in axes[2]:
        ax.set_xlabel("time (s)")
    axes[0][0].legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
