"""Validation report: how well a model matches a measured data set (paper section 4).

For each braking level of the data set the model's braking run (restarted from its cruise
state) is compared with every measured repetition:

* the paper's error terms eps_u, eps_v, eps_tau per signal and their sums (Figs. 11-13, 18),
  over the tuning window [t_b, t_b + T0];
* Pearson's R over the first second of braking (Table 2) and the RMS error per signal.

Written to the folder the user names (never over existing report files unless asked):
``errors.csv`` (per run and signal), ``errors_by_level.csv`` (mean over repetitions, the
paper's bars), ``agreement.csv`` (R and RMS per run and signal), ``agreement_by_level.csv``,
``time_histories_<level>.png`` (measured repetitions vs simulation, tuning window shaded),
``errors.png`` (stacked eps_u, eps_v, eps_tau per signal and level) and ``report.md``.
"""

import dataclasses
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.evaluation.cost import (
    DEFAULT_CORRELATION_WINDOW_S,
    DEFAULT_SIGNALS,
    DEFAULT_WINDOW_S,
    agreement_table,
    cost,
)
from scooter_drake.evaluation.prepared import PreparedRun, with_braking_level
from scooter_drake.io import atomic_write, write_frame
from scooter_drake.schema import level_name
from scooter_drake.viz import save_figure

LABELS = {
    "ax_deck_mps2": "deck a$_x$ [m/s$^2$]",
    "gyro_trunk_y_radps": "trunk $\\omega_y$ [rad/s]",
    "gyro_thigh_z_radps": "thigh $\\omega_z$ [rad/s]",
    "gyro_shank_z_radps": "shank $\\omega_z$ [rad/s]",
}


def simulate_levels(
    config: SimulationConfig, levels, *, after_s: float = 3.0, extra_systems=()
) -> dict:
    """The model's braking run at each level, from one cruise state, to t_b + ``after_s``."""
    from scooter_drake.simulate import cruise_state, simulate_from

    saved = cruise_state(config, lead_s=0.5, extra_systems=extra_systems)
    t_end = config.maneuver.t_brake_s + after_s
    return {
        level: simulate_from(
            with_braking_level(config, level),
            saved,
            end_time_s=t_end,
            extra_systems=extra_systems,
            strict=False,
        )
        for level in sorted(set(levels), reverse=True)
    }


def compare(
    config: SimulationConfig,
    runs: list[PreparedRun],
    *,
    signals=DEFAULT_SIGNALS,
    window_s: float = DEFAULT_WINDOW_S,
    correlation_window_s: float = DEFAULT_CORRELATION_WINDOW_S,
    simulated: dict | None = None,
    extra_systems=(),
) -> dict:
    """Error and agreement tables of ``config`` against ``runs`` (and the simulated runs)."""
    simulated = simulated or simulate_levels(
        config, [r.braking_level for r in runs], extra_systems=extra_systems
    )
    t_b_sim = config.maneuver.t_brake_s
    errors, agreement = [], []
    for run in runs:
        frame = simulated[run.braking_level]
        table = cost(frame, run.data, t_b_sim, run.t_brake_s, signals, window_s).table
        table = table.reset_index()
        agree = agreement_table(
            frame, run.data, t_b_sim, run.t_brake_s, signals, correlation_window_s
        ).reset_index()
        for frame_out, rows in ((table, errors), (agree, agreement)):
            frame_out.insert(0, "level", level_name(run.braking_level))
            frame_out.insert(1, "run_id", run.run_id)
            rows.append(frame_out)
    errors = pd.concat(errors, ignore_index=True)
    agreement = pd.concat(agreement, ignore_index=True)
    terms = ["eps_u", "eps_v", "eps_tau", "eps"]
    errors_by_level = errors.groupby(["level", "signal"], sort=False)[terms].mean().reset_index()
    agreement_by_level = (
        agreement.groupby(["level", "signal"], sort=False)[["pearson_r", "rms_error"]]
        .mean()
        .reset_index()
    )
    totals = errors.groupby(["level", "run_id"], sort=False)["eps"].sum().groupby("level").mean()
    return {
        "errors": errors,
        "errors_by_level": errors_by_level,
        "agreement": agreement,
        "agreement_by_level": agreement_by_level,
        "totals": totals.rename("total_eps").reset_index(),
        "simulated": simulated,
    }


def _plot_time_histories(level, runs, frame, t_b_sim, signals, window_s):
    fig, axes = plt.subplots(len(signals), 1, figsize=(8, 2.2 * len(signals)), sharex=True)
    axes = np.atleast_1d(axes)
    for axis, signal in zip(axes, signals, strict=True):
        for number, run in enumerate(runs):
            axis.plot(
                run.data.time_s - run.t_brake_s,
                run.data[signal],
                color="tab:blue",
                linewidth=0.8,
                alpha=0.7,
                label="measured" if number == 0 else None,
            )
        axis.plot(
            frame.time_s - t_b_sim, frame[signal], "--", color="tab:orange", label="simulated"
        )
        axis.axvspan(0.0, window_s, color="tab:red", alpha=0.12, label="tuning window")
        axis.set_ylabel(LABELS.get(signal, signal))
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{level_name(runs[0].braking_level)} braking: measured vs simulated")
    axes[-1].set_xlabel("time from braking onset $t - t_b$ [s]")
    axes[-1].set_xlim(-0.5, 2.5)
    fig.tight_layout()
    return fig


def _plot_errors(errors_by_level, signals):
    levels = list(dict.fromkeys(errors_by_level.level))
    fig, axes = plt.subplots(1, len(levels), figsize=(4 * len(levels), 3.5), sharey=True)
    axes = np.atleast_1d(axes)
    for axis, level in zip(axes, levels, strict=True):
        rows = errors_by_level[errors_by_level.level == level].set_index("signal").loc[signals]
        bottom = np.zeros(len(signals))
        for term, colour in (
            ("eps_u", "tab:blue"),
            ("eps_v", "tab:orange"),
            ("eps_tau", "tab:green"),
        ):
            axis.bar(range(len(signals)), rows[term], bottom=bottom, color=colour, label=term)
            bottom += rows[term].to_numpy()
        axis.set_xticks(range(len(signals)))
        axis.set_xticklabels([s.split("_")[1] for s in signals], rotation=30)
        axis.set_title(f"{level}: total {bottom.sum():.2f}")
        axis.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("error $\\varepsilon$ [-] (each term saturates at 1)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def write_report(
    config: SimulationConfig,
    runs: list[PreparedRun],
    out_dir: str | Path,
    *,
    signals=DEFAULT_SIGNALS,
    window_s: float = DEFAULT_WINDOW_S,
    overwrite: bool = False,
    title: str = "Validation report",
    extra_systems=(),
) -> dict:
    """Compare ``config`` with ``runs`` and write the report files to ``out_dir``."""
    out_dir = Path(out_dir)
    report = out_dir / "report.md"
    if report.exists() and not overwrite:
        raise FileExistsError(f"{report} exists: choose another folder or pass overwrite")
    tables = compare(config, runs, signals=signals, window_s=window_s, extra_systems=extra_systems)
    for name in ("errors", "errors_by_level", "agreement", "agreement_by_level", "totals"):
        write_frame(tables[name], out_dir / f"{name}.csv")
    t_b_sim = config.maneuver.t_brake_s
    for level, frame in tables["simulated"].items():
        level_runs = [r for r in runs if r.braking_level == level]
        fig = _plot_time_histories(level, level_runs, frame, t_b_sim, signals, window_s)
        save_figure(fig, out_dir / f"time_histories_{level_name(level)}.png")
    save_figure(_plot_errors(tables["errors_by_level"], list(signals)), out_dir / "errors.png")
    pivot_eps = tables["errors_by_level"].pivot(index="signal", columns="level", values="eps")
    pivot_r = tables["agreement_by_level"].pivot(
        index="signal", columns="level", values="pearson_r"
    )
    text = [
        f"# {title}",
        "",
        f"{len(runs)} measured runs; tuning window T0 = {window_s} s from each run's onset; "
        "Pearson R over the first 1 s of braking.",
        "",
        "## Error per signal (eps_u + eps_v + eps_tau, mean over repetitions; paper Figs. 11-13)",
        "",
        _markdown(pivot_eps),
        "",
        "Total per level: "
        + ", ".join(f"{r.level} {r.total_eps:.2f}" for r in tables["totals"].itertuples()),
        "",
        "## Pearson R (paper Table 2)",
        "",
        _markdown(pivot_r),
        "",
        "Figures: `errors.png`, "
        + ", ".join(f"`time_histories_{level_name(lv)}.png`" for lv in tables["simulated"]),
        "",
    ]
    with atomic_write(report) as handle:
        handle.write("\n".join(text))
    return tables


def _markdown(table: pd.DataFrame) -> str:
    columns = list(table.columns)
    lines = [
        "| signal | " + " | ".join(map(str, columns)) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for index, row in table.iterrows():
        lines.append(f"| {index} | " + " | ".join(f"{v:.2f}" for v in row.to_numpy()) + " |")
    return "\n".join(lines)


def default_validation_config(config: SimulationConfig) -> SimulationConfig:
    """The anatomical rider is needed for the body signals: switch to it when lumped."""
    if config.model.rider == "anatomical":
        return config
    return dataclasses.replace(config, model=dataclasses.replace(config.model, rider="anatomical"))
