"""Standard figures of a simulated or measured run (matplotlib, SI units on every axis)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from scooter_drake.io import atomic_write  # noqa: E402


def plot_maneuver(frame: pd.DataFrame, *, t_brake_s: float | None = None, title: str = ""):
    """Wheel speeds, forward speed and deck a_x over time, braking onset marked.

    Returns the matplotlib Figure.
    """
    t_brake_s = frame.attrs.get("t_brake_s") if t_brake_s is None else t_brake_s
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    time = frame["time_s"]
    axes[0].plot(time, frame["omega_front_radps"], label="front wheel")
    axes[0].plot(time, frame["omega_rear_radps"], label="rear wheel", linestyle="--")
    axes[0].set_ylabel("wheel spin rate [rad/s]")
    axes[0].legend(loc="upper left")
    if "speed_mps" in frame:
        axes[1].plot(time, frame["speed_mps"] * 3.6, color="tab:green")
        axes[1].set_ylabel("forward speed [km/h]")
    axes[2].plot(time, frame["ax_deck_mps2"], color="tab:red", linewidth=0.8)
    axes[2].set_ylabel("deck a$_x$ (specific force) [m/s$^2$]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
        if t_brake_s is not None:
            axis.axvline(t_brake_s, color="k", linestyle=":", linewidth=1.0)
    if t_brake_s is not None:
        axes[0].annotate(
            "braking onset $t_b$",
            xy=(t_brake_s, axes[0].get_ylim()[1]),
            xytext=(4, -12),
            textcoords="offset points",
            fontsize=8,
        )
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically (PNG, PDF or SVG by extension) and close it."""
    path = Path(path)
    with atomic_write(path, binary=True) as handle:
        fig.savefig(handle, format=path.suffix.lstrip(".") or "png", dpi=120)
    plt.close(fig)
    return path


def plot_levels(frames: dict, *, t_brake_s: float | None = None, title: str = ""):
    """Several runs overlaid (e.g. heavy, medium, light): wheel speeds, forward speed, deck a_x.

    ``frames`` maps a label to a run DataFrame. Front wheel solid, rear dashed, one colour per
    run. Returns the matplotlib Figure.
    """
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for number, (label, frame) in enumerate(frames.items()):
        color = f"C{number}"
        time = frame["time_s"]
        axes[0].plot(time, frame["omega_front_radps"], color=color, label=f"{label} front")
        axes[0].plot(
            time, frame["omega_rear_radps"], color=color, linestyle="--", label=f"{label} rear"
        )
        axes[1].plot(time, frame["speed_mps"] * 3.6, color=color, label=label)
        axes[2].plot(time, frame["ax_deck_mps2"], color=color, linewidth=0.8, label=label)
        if t_brake_s is None:
            t_brake_s = frame.attrs.get("t_brake_s")
    axes[0].set_ylabel("wheel spin rate [rad/s]")
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[1].set_ylabel("forward speed [km/h]")
    axes[2].set_ylabel("deck a$_x$ (specific force) [m/s$^2$]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
        if t_brake_s is not None:
            axis.axvline(t_brake_s, color="k", linestyle=":", linewidth=1.0)
    if title:
        fig.suptitle(title)
    return fig


BODY_RATE_COLUMNS = {
    "trunk w_y": "gyro_trunk_y_radps",
    "thigh w_z": "gyro_thigh_z_radps",
    "shank w_z": "gyro_shank_z_radps",
}


def plot_body_rates(frames: dict, *, t_brake_s: float | None = None, title: str = ""):
    """The paper's body signals (trunk w_y, thigh and shank w_z) of anatomical-rider runs.

    ``frames`` maps a label to a run DataFrame with the ``gyro_*`` columns. Returns the Figure.
    """
    fig, axes = plt.subplots(
        len(BODY_RATE_COLUMNS), 1, figsize=(9, 7), sharex=True, constrained_layout=True
    )
    for number, (label, frame) in enumerate(frames.items()):
        for axis, column in zip(axes, BODY_RATE_COLUMNS.values(), strict=True):
            axis.plot(frame["time_s"], frame[column], color=f"C{number}", label=label)
        if t_brake_s is None:
            t_brake_s = frame.attrs.get("t_brake_s")
    for axis, name in zip(axes, BODY_RATE_COLUMNS, strict=True):
        axis.set_ylabel(f"{name} [rad/s]")
        axis.grid(True, alpha=0.3)
        if t_brake_s is not None:
            axis.axvline(t_brake_s, color="k", linestyle=":", linewidth=1.0)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return fig
