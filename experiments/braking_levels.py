"""Simulate the paper's three braking levels and print their braking metrics (README table).

python experiments/braking_levels.py [--figure docs/figures/heavy_lumped.png]
"""

import argparse

import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.evaluation.metrics import braking_metrics
from scooter_drake.schema import BRAKING_LEVELS
from scooter_drake.simulate import simulate
from scooter_drake.viz import plot_maneuver, save_figure

COLUMNS = {
    "initial_speed_mps": ("speed at t_b [km/h]", 3.6),
    "stopping_time_s": ("stopping time [s]", 1.0),
    "stopping_distance_m": ("stopping distance [m]", 1.0),
    "mean_decel_mps2": ("mean deceleration [m/s^2]", 1.0),
    "mfdd_mps2": ("MFDD [m/s^2]", 1.0),
    "peak_decel_mps2": ("peak deceleration [m/s^2]", 1.0),
    "rear_lock_duration_s": ("rear lock [s]", 1.0),
    "front_lock_duration_s": ("front lock [s]", 1.0),
}


def markdown(table: pd.DataFrame) -> str:
    header = "| " + " | ".join(table.columns) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    rows = [
        "| " + " | ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in row) + " |"
        for row in table.itertuples(index=False)
    ]
    return "\n".join([header, rule, *rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--figure", help="write the heavy maneuver's figure here")
    args = parser.parse_args()
    rows = []
    for name, level in BRAKING_LEVELS.items():
        config = SimulationConfig()
        config.maneuver.braking_level = level
        frame = simulate(config)
        metrics = braking_metrics(frame, config.maneuver.t_brake_s)
        row = {"level": name, "S_b": level}
        row.update({label: metrics[key] * scale for key, (label, scale) in COLUMNS.items()})
        rows.append(row)
        if name == "heavy" and args.figure:
            fig = plot_maneuver(frame, title="heavy braking (S_b = 1), lumped rider")
            save_figure(fig, args.figure)
    print(markdown(pd.DataFrame(rows)))


if __name__ == "__main__":
    main()
