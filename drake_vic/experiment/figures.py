"""The panels of paper Fig. 3 from a run's log, with autonomous windows shaded green and
human-interaction windows shaded orange, as in the paper; the scenario's phases are named
along the top and their boundaries drawn as grey lines, and a legend on the figure
explains the shading and the force band."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_vic.experiment.metrics import AUTONOMOUS_GAMMA, contact_force

__all__ = ["phase_spans", "plot_run", "shade_windows", "windows"]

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


def phase_spans(log: dict) -> list[tuple[str, float, float]]:
    """``(name, start, end)`` of each phase the log reaches (its ``phase`` index per sample
    and ``phase_names``), in order."""
    t = np.asarray(log["t"])
    if "phase" not in log or "phase_names" not in log or t.size == 0:
        return []
    phase = np.asarray(log["phase"])
    names = [str(n) for n in np.asarray(log["phase_names"])]
    starts = np.flatnonzero(np.r_[True, np.diff(phase) != 0])
    ends = list(starts[1:]) + [len(t) - 1]  # a phase runs to where the next begins
    return [(names[int(phase[a])], float(t[a]), float(t[b])) for a, b in zip(starts, ends)]


def _name_phases(axes, log: dict) -> None:
    """The phase names above the top panel, the boundaries as grey lines in every panel."""
    from matplotlib.transforms import blended_transform_factory

    spans = phase_spans(log)
    top = axes[0]
    where = blended_transform_factory(top.transData, top.transAxes)
    for k, (name, a, b) in enumerate(spans):
        if k:
            for ax in axes:
                ax.axvline(a, color="0.4", lw=0.6, ls="-", alpha=0.6)
        shown = name.replace("teach:", "teaching ").replace("auto:", "robot alone ")
        top.text(0.5 * (a + b), 1.02, shown, transform=where, ha="center",
                 va="bottom", fontsize=8, clip_on=False)


def _figure_legend(fig) -> None:
    """What the shading and the band mean, once for every panel."""
    from matplotlib.patches import Patch

    fig.legend(handles=[
        Patch(color=GREEN, alpha=0.35, label="autonomous: γ ≥ 0.95, nobody holding the handle"),
        Patch(color=ORANGE, alpha=0.35, label="a person holds the handle (teaching)"),
        Patch(color="tab:blue", alpha=0.15, label="force band 5 ± 5 N (in contact)"),
    ], loc="upper center", ncol=3, fontsize=8, frameon=False, bbox_to_anchor=(0.5, 0.975))


_COLORS = ["tab:red", "tab:green", "tab:blue", "tab:purple"]


def _new_figure(path):
    """A figure of 7 panels sharing the time axis: off-screen when it is saved to ``path``."""
    if path is not None:
        # draw off-screen without touching the session's backend (a notebook keeps inline)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(12, 15))
        FigureCanvasAgg(fig)
        return fig, fig.subplots(7, 1, sharex=True)
    import matplotlib.pyplot as plt

    return plt.subplots(7, 1, figsize=(12, 15), sharex=True)


def _plot_position(ax, t, log: dict) -> None:
    """The TCP position and the desired one, in the base frame."""
    for i, c in enumerate("xyz"):
        ax.plot(t, log["pose"][:, i], color=_COLORS[i], lw=1.0, label=f"$p_{c}$")
        ax.plot(t, log["pose_desired"][:, i], color=_COLORS[i], lw=1.0, ls="--",
                label=f"$p^{{des}}_{c}$")
    ax.set_ylabel("position [m]\n(base frame)")
    ax.legend(ncol=6, fontsize=7, loc="upper right")


def _plot_orientation(ax, t, log: dict) -> None:
    """The TCP orientation quaternion and the desired one."""
    for i, c in enumerate("wxyz"):
        ax.plot(t, log["pose"][:, 3 + i], color=_COLORS[i], lw=1.0, label=f"$q_{c}$")
        ax.plot(t, log["pose_desired"][:, 3 + i], color=_COLORS[i], lw=1.0, ls="--",
                label="desired (dashed)" if i == 0 else None)
    ax.set_ylabel("orientation\n(quaternion)")
    ax.legend(ncol=5, fontsize=7, loc="upper right")


def _plot_force(ax, t, log: dict) -> None:
    """The normal contact force (ground truth and F/T) against the 5 ± 5 N band."""
    ax.plot(t, contact_force(log["contact_wrench"]), color="k", lw=0.8,
            label="contact (ground truth)")
    ax.plot(t, -np.asarray(log["wrench_measured"])[:, 2], color="tab:gray", lw=0.5, alpha=0.7,
            label="F/T $-f_z$")
    ax.axhline(5.0, color="tab:blue", ls=":", lw=1.0, label="target 5 N")
    ax.axhspan(0.0, 10.0, color="tab:blue", alpha=0.07, label="band 5 ± 5 N")
    ax.set_ylabel("normal force [N]")
    ax.legend(ncol=3, fontsize=7, loc="upper right")


def _plot_stiffness(ax, t, log: dict) -> None:
    """The translational stiffness (left axis) and the rotational one (right axis)."""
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


def _plot_tank(ax, t, log: dict, summary: dict | None) -> None:
    """The tank energy against T_min (left axis), its power and filtered power (right)."""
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


def _plot_autonomy(ax, t, log: dict) -> None:
    """The autonomy γ and the learning factor ζ."""
    ax.plot(t, log["autonomy"], color="tab:green", lw=1.2, label="$\\gamma$")
    ax.plot(t, log["learning_factor"], color="tab:brown", lw=0.8, ls="--", label="$\\zeta$")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("autonomy")
    ax.legend(fontsize=7, loc="upper right")


def _plot_period(ax, t, log: dict) -> None:
    """The period used, T_d, over the AFO channels' periods when the log has them."""
    ax.plot(t, log["period"], color="k", lw=1.2, label="$T_d$ (the task period)")
    if "periods" in log:
        from matplotlib.lines import Line2D

        periods = np.asarray(log["periods"]).reshape(len(t), -1)
        for i in range(periods.shape[1]):
            ax.plot(t, periods[:, i], lw=0.5, alpha=0.5)
        ax.add_artist(ax.legend(handles=[Line2D([], [], color="tab:gray", lw=0.5)], labels=[
            f"the {periods.shape[1]} AFO channels' periods (thin, a colour each)"],
            fontsize=7, loc="upper left"))
    ax.set_ylabel("period [s]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper right", ncol=4)


def plot_run(log: dict, summary: dict | None, path: str | Path | None = None, *,
             t_range: tuple[float, float] | None = None):
    """Draw the Fig. 3 panels; save to ``path`` when given. Returns the matplotlib figure."""
    fig, axes = _new_figure(path)
    t = np.asarray(log["t"])
    _plot_position(axes[0], t, log)
    _plot_orientation(axes[1], t, log)
    _plot_force(axes[2], t, log)
    _plot_stiffness(axes[3], t, log)
    _plot_tank(axes[4], t, log, summary)
    _plot_autonomy(axes[5], t, log)
    _plot_period(axes[6], t, log)
    for ax in axes:
        shade_windows(ax, log)
        ax.grid(alpha=0.3)
    _name_phases(axes, log)
    _figure_legend(fig)
    if t_range is not None:
        axes[-1].set_xlim(*t_range)
    title = "drake_vic wiping run"
    if summary:
        title += f" — {summary.get('scenario', '')} ({summary.get('profile', '')} profile)"
    fig.suptitle(title, y=0.995)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
