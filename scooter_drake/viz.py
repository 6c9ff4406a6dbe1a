"""Standard figures of a simulated or measured run (matplotlib, SI units on every axis)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from scooter_drake.io import atomic_write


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
    _finish_maneuver_axes(axes, t_brake_s)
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


def _finish_maneuver_axes(axes, t_brake_s: float | None) -> None:
    """Deck a_x label, time axis, grids and the braking onset line of the three maneuver axes."""
    axes[2].set_ylabel("deck a$_x$ (specific force) [m/s$^2$]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
        if t_brake_s is not None:
            axis.axvline(t_brake_s, color="k", linestyle=":", linewidth=1.0)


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
    _finish_maneuver_axes(axes, t_brake_s)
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


# --------------------------------------------------------------------------------------------
# Sweeps (scooter_drake.sweep): metric vs parameter, heat map of two parameters

_QUANTITY_LABELS = {
    "braking_level": "brake lever S$_b$",
    "brake_split": "front share of the brake torque",
    "rider_mass_kg": "rider mass",
    "road_friction": "road friction level",
    "initial_speed_kmh": "initial speed (motor cut-off)",
    "stopping_distance_m": "stopping distance",
    "stopping_time_s": "stopping time",
    "mfdd_mps2": "MFDD",
    "mean_decel_mps2": "mean deceleration",
    "peak_decel_mps2": "peak deceleration",
    "initial_speed_mps": "speed at braking onset",
}
# Unit of a name from its SI suffix (longest first).
_SUFFIX_UNITS = (
    ("_Nm_per_rad", "N m/rad"),
    ("_radps", "rad/s"),
    ("_mps2", "m/s$^2$"),
    ("_mps", "m/s"),
    ("_kmh", "km/h"),
    ("_rad", "rad"),
    ("_Nm", "N m"),
    ("_kg", "kg"),
    ("_m2", "m$^2$"),
    ("_m", "m"),
    ("_s", "s"),
    ("_N", "N"),
)


def quantity_label(name: str, unit: str = "") -> str:
    """Axis label ``"<quantity> [<unit>]"`` of a column: unit given, or from the SI suffix of the
    name (``_mps2`` -> m/s^2, ...), or ``-`` (dimensionless)."""
    if not unit:
        unit = next((u for suffix, u in _SUFFIX_UNITS if name.endswith(suffix)), "-")
    text = _QUANTITY_LABELS.get(name, name.replace("_", " "))
    return f"{text} [{unit}]"


def plot_sweep_metric(
    table: pd.DataFrame, x: str, metric: str, *, by: str | None = None, units=None, title=""
):
    """``metric`` against parameter ``x`` of a sweep table: one line per value of ``by`` (up to
    12 distinct values; more: a scatter coloured by ``by``). Other parameters are averaged over
    (lines) or left as scatter. Returns the Figure."""
    import numpy as np

    units = units or {}
    fig, axis = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if by is not None and table[by].nunique() > 12:
        points = axis.scatter(table[x], table[metric], c=table[by], cmap="viridis", s=18)
        fig.colorbar(points, ax=axis, label=quantity_label(by, units.get(by, "")))
    else:
        groups = [(None, table)] if by is None else sorted(table.groupby(by), key=lambda g: g[0])
        for number, (value, group) in enumerate(groups):
            mean = group.groupby(x)[metric].mean().sort_index()
            label = None if by is None else f"{value:g}"
            axis.plot(mean.index, mean.to_numpy(dtype=float), marker="o", color=f"C{number}",
                      label=label)  # fmt: skip
        if by is not None:
            axis.legend(title=quantity_label(by, units.get(by, "")), fontsize=8)
    axis.set_xlabel(quantity_label(x, units.get(x, "")))
    axis.set_ylabel(quantity_label(metric, units.get(metric, "")))
    axis.grid(True, alpha=0.3)
    if not np.isfinite(table[metric].to_numpy(dtype=float)).any():
        axis.text(0.5, 0.5, "no finite values", transform=axis.transAxes, ha="center")
    name = quantity_label(metric).split(" [")[0]
    axis.set_title(title or f"{name} by {quantity_label(x).split(' [')[0]}")
    return fig


def plot_sweep_heatmap(table: pd.DataFrame, x: str, y: str, metric: str, *, units=None, title=""):
    """Heat map of ``metric`` over parameters ``x`` and ``y`` (mean over other parameters) for a
    grid; for scattered (random) designs a scatter coloured by the metric. NaN cells (e.g. no
    stop) are blank. Returns the Figure."""
    import numpy as np

    units = units or {}
    fig, axis = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    label = quantity_label(metric, units.get(metric, ""))
    if table[x].nunique() * table[y].nunique() <= max(4 * len(table), 1) and (
        table[x].nunique() <= 40 and table[y].nunique() <= 40
    ):
        grid = table.pivot_table(index=y, columns=x, values=metric, aggfunc="mean", dropna=False)
        grid = grid.sort_index().sort_index(axis=1)
        image = axis.imshow(
            grid.to_numpy(dtype=float), origin="lower", aspect="auto", cmap="viridis"
        )
        axis.set_xticks(range(grid.shape[1]), [f"{v:g}" for v in grid.columns])
        axis.set_yticks(range(grid.shape[0]), [f"{v:g}" for v in grid.index])
        values = grid.to_numpy(dtype=float)
        if values.size <= 120:
            for (row, col), value in np.ndenumerate(values):
                if np.isfinite(value):
                    axis.text(col, row, f"{value:.3g}", ha="center", va="center", fontsize=7,
                              color="w")  # fmt: skip
    else:
        image = axis.scatter(table[x], table[y], c=table[metric], cmap="viridis", s=24)
    fig.colorbar(image, ax=axis, label=label)
    if not title and table[metric].isna().any():
        title = f"{label.split(' [')[0]} (blank: NaN, e.g. no stop within the record)"
    axis.set_xlabel(quantity_label(x, units.get(x, "")))
    axis.set_ylabel(quantity_label(y, units.get(y, "")))
    axis.set_title(title or label.split(" [")[0])
    return fig
