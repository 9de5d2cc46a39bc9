"""The panels of paper Fig. 3 from a run's log, with autonomous windows shaded green and
human-interaction windows shaded orange, as in the paper."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_vic.experiment.metrics import AUTONOMOUS_GAMMA, contact_force

__all__ = ["plot_run", "shade_windows", "windows"]

GREEN = "#8fd18f"
ORANGE = "#f6b26b"


def windows(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous ``(start, end)`` intervals of ``t`` where ``mask`` holds."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return []
    d = np.diff(mask.astype(int))
    starts = list(np.flatnonzero(d == 1) + 1)
    ends = list(np.flatnonzero(d == -1) + 1)
    if mask[0]:
        starts.insert(0, 0)
    if mask[-1]:
        ends.append(len(mask) - 1)
    return [(float(t[s]), float(t[e])) for s, e in zip(starts, ends)]


def shade_windows(ax, log: dict) -> None:
    t = np.asarray(log["t"])
    grasp = np.asarray(log["operator_grasping"]).astype(bool)
    auto = (np.asarray(log["autonomy"]) >= AUTONOMOUS_GAMMA) & ~grasp
    for a, b in windows(t, auto):
        ax.axvspan(a, b, color=GREEN, alpha=0.35, lw=0)
    for a, b in windows(t, grasp):
        ax.axvspan(a, b, color=ORANGE, alpha=0.35, lw=0)


def plot_run(log: dict, summary: dict | None, path: str | Path | None = None, *,
             t_range: tuple[float, float] | None = None):
    """Draw the Fig. 3 panels; save to ``path`` when given. Returns the matplotlib figure."""
    if path is not None:
        # draw off-screen without touching the session's backend (a notebook keeps inline)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(12, 15))
        FigureCanvasAgg(fig)
        axes = fig.subplots(7, 1, sharex=True)
    else:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(7, 1, figsize=(12, 15), sharex=True)
    t = np.asarray(log["t"])
    colors = ["tab:red", "tab:green", "tab:blue", "tab:purple"]

    ax = axes[0]
    for i, c in enumerate("xyz"):
        ax.plot(t, log["pose"][:, i], color=colors[i], lw=1.0, label=f"$p_{c}$")
        ax.plot(t, log["pose_desired"][:, i], color=colors[i], lw=1.0, ls="--",
                label=f"$p^{{des}}_{c}$")
    ax.set_ylabel("position [m]\n(base frame)")
    ax.legend(ncol=6, fontsize=7, loc="upper right")

    ax = axes[1]
    for i, c in enumerate("wxyz"):
        ax.plot(t, log["pose"][:, 3 + i], color=colors[i], lw=1.0, label=f"$q_{c}$")
        ax.plot(t, log["pose_desired"][:, 3 + i], color=colors[i], lw=1.0, ls="--")
    ax.set_ylabel("orientation\n(quaternion)")
    ax.legend(ncol=4, fontsize=7, loc="upper right")

    ax = axes[2]
    ax.plot(t, contact_force(log["contact_wrench"]), color="k", lw=0.8,
            label="contact (ground truth)")
    ax.plot(t, -np.asarray(log["wrench_measured"])[:, 2], color="tab:gray", lw=0.5, alpha=0.7,
            label="F/T $-f_z$")
    ax.axhline(5.0, color="tab:blue", ls=":", lw=1.0, label="target 5 N")
    ax.axhspan(0.0, 10.0, color="tab:blue", alpha=0.05)
    ax.set_ylabel("normal force [N]")
    ax.legend(ncol=3, fontsize=7, loc="upper right")

    ax = axes[3]
    labels = ["$k_x$", "$k_y$", "$k_z$", "$k_{rx}$", "$k_{ry}$", "$k_{rz}$"]
    for i in range(3):
        ax.plot(t, log["stiffness"][:, i], lw=1.0, label=labels[i])
    ax.set_ylabel("stiffness\n[N/m]")
    ax2 = ax.twinx()
    for i in range(3, 6):
        ax2.plot(t, log["stiffness"][:, i], lw=0.8, ls="--", label=labels[i])
    ax2.set_ylabel("[N m/rad]")
    ax.legend(ncol=3, fontsize=7, loc="upper left")
    ax2.legend(ncol=3, fontsize=7, loc="upper right")

    ax = axes[4]
    ax.plot(t, log["tank_energy"], color="tab:orange", lw=1.0, label="$T(s)$ [J]")
    if summary and "T_min_J" in summary:
        ax.axhline(summary["T_min_J"], color="tab:orange", ls=":", lw=0.8, label="$T_{min}$")
    ax.set_ylabel("tank energy [J]")
    ax2 = ax.twinx()
    ax2.plot(t, log["tank_power"], color="tab:cyan", lw=0.5, label="$\\dot T$ [W]")
    ax2.plot(t, log["tank_power_filtered"], color="tab:blue", lw=1.0, label="$\\xi$ [W]")
    ax2.set_ylabel("power [W]")
    ax.legend(fontsize=7, loc="upper left")
    ax2.legend(fontsize=7, loc="upper right")

    ax = axes[5]
    ax.plot(t, log["autonomy"], color="tab:green", lw=1.2, label="$\\gamma$")
    ax.plot(t, log["learning_factor"], color="tab:brown", lw=0.8, ls="--", label="$\\zeta$")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("autonomy")
    ax.legend(fontsize=7, loc="upper right")

    ax = axes[6]
    ax.plot(t, log["period"], color="k", lw=1.2, label="$T_d$")
    if "periods" in log:
        for i in range(np.asarray(log["periods"]).shape[1]):
            ax.plot(t, log["periods"][:, i], lw=0.5, alpha=0.5)
    ax.set_ylabel("period [s]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper right")

    for ax in axes:
        shade_windows(ax, log)
        ax.grid(alpha=0.3)
    if t_range is not None:
        axes[-1].set_xlim(*t_range)
    title = "drake_vic wiping run"
    if summary:
        title += f" — {summary.get('scenario', '')} ({summary.get('profile', '')} profile)"
    fig.suptitle(title + "   green: autonomous, orange: human interaction")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
