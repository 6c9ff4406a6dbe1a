"""Linearised cruise modes of both riders, and the a_x oscillation of braking beside them.

    python experiments/modes_report.py [--riders lumped anatomical]

For each rider: one cruise simulated (``simulate.cruise_state``), the in-plane modes below 30 Hz
of the finite-difference step map about it (``scooter_drake.modes.cruise_modes``), then heavy,
medium and light braking restarted from that cruise, and the dominant frequency of the deck a_x
over [t_b + 0.3, t_b + 2] s (detrended, ``modes.braking_ax_frequency``) set beside the rider's
fore-aft sway mode (for the welded lumped rider, beside its deck pitch mode). About 25 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import pandas as pd

from scooter_drake import modes
from scooter_drake.config import SimulationConfig
from scooter_drake.schema import BRAKING_LEVELS
from scooter_drake.simulate import cruise_state, simulate_from

WINDOW_S = (0.3, 2.0)


def rider_report(rider: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    config = SimulationConfig()
    config.model.rider = rider
    config.numerics.static_term_period_s = 0.0  # the linearised step evaluates S every step
    start = time.perf_counter()
    saved = cruise_state(config)
    cruise_wall = time.perf_counter() - start
    start = time.perf_counter()
    lin = modes.cruise_linearization(config, saved)
    table = modes.modes_table(lin)
    lin_wall = time.perf_counter() - start
    sway = modes.sway_mode(table)
    if sway is None:  # welded rider: it swings fore-aft with the deck pitch mode
        reference = table[table["label"].str.contains("pitch")].iloc[0]
        reference_name = "deck pitch mode"
    else:
        reference, reference_name = sway, "sway mode"
    rows = []
    t_b = config.maneuver.t_brake_s
    for name, level in BRAKING_LEVELS.items():
        braking = dataclasses.replace(config.maneuver, braking_level=level)
        frame = simulate_from(
            dataclasses.replace(config, maneuver=braking), saved, end_time_s=t_b + WINDOW_S[1]
        )
        f_ax = modes.braking_ax_frequency(frame, t_b, window_s=WINDOW_S)
        rows.append(
            {
                "level": name,
                "a_x dominant [Hz]": round(f_ax, 2),
                f"{reference_name} [Hz]": round(float(reference["frequency_Hz"]), 2),
                "ratio": round(f_ax / float(reference["frequency_Hz"]), 2),
            }
        )
    print(
        f"\n## {rider} rider (cruise {saved.time_s:.1f} s simulated in {cruise_wall:.1f} s, "
        f"linearised in {lin_wall:.2f} s, {lin.steps} steps, state {lin.A.shape[0]} after "
        f"removing {', '.join(lin.removed)}; constraint leak {lin.constraint_leak:.1e})\n"
    )
    shown = table.copy()
    shown["frequency_Hz"] = shown["frequency_Hz"].round(2)
    for column in ("damping_ratio", "in_plane_share", "rider_share", "sway_ratio"):
        shown[column] = shown[column].round(3)
    print(shown.to_markdown(index=False) if _has_tabulate() else shown.to_string(index=False))
    print()
    comparison = pd.DataFrame(rows)
    print(
        comparison.to_markdown(index=False)
        if _has_tabulate()
        else comparison.to_string(index=False)
    )
    return table, comparison


def _has_tabulate() -> bool:
    try:
        import tabulate  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--riders", nargs="+", default=["lumped", "anatomical"])
    args = parser.parse_args(argv)
    pd.set_option("display.width", 200)
    pd.set_option("display.max_colwidth", 100)
    for rider in args.riders:
        rider_report(rider)


if __name__ == "__main__":
    main()
