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
