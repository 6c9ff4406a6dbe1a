"""Reproduce the paper's body-signal peaks with the anatomical rider and Table 6 gains.

Simulates the maneuver once up to the cruise before braking, then restarts heavy, medium and
light braking from that saved state, and prints the positive and negative peaks of trunk w_y,
thigh w_z and shank w_z in the first second of braking beside the paper's numerical values
(Vella et al. 2026, section 4) with the ratio simulated / paper. Also prints wheel lock and stop.

    python experiments/reproduce_paper.py [--time-step 0.005] [--config cfg.yaml]
"""

import argparse
import dataclasses
import time

import numpy as np
import pandas as pd

from scooter_drake.config import load_config
from scooter_drake.evaluation.metrics import braking_metrics
from scooter_drake.schema import BRAKING_LEVELS
from scooter_drake.simulate import cruise_state, simulate_from

SIGNALS = {
    "trunk w_y": "gyro_trunk_y_radps",
    "thigh w_z": "gyro_thigh_z_radps",
    "shank w_z": "gyro_shank_z_radps",
}
# The paper's model (section 4): (first peak, second peak) per level and signal [rad/s].
PAPER_MODEL = {
    "heavy": {"trunk w_y": (0.33, -0.20), "thigh w_z": (-0.53, 0.23), "shank w_z": (-0.50, 0.23)},
    "medium": {"trunk w_y": (0.22, -0.11), "thigh w_z": (-0.27, 0.12), "shank w_z": (-0.26, 0.12)},
    "light": {"trunk w_y": (0.14, -0.07), "thigh w_z": (-0.15, 0.05), "shank w_z": (-0.14, 0.04)},
}
WINDOW_S = 1.0  # peaks in the first second of braking


def peaks(frame: pd.DataFrame, t_b: float, column: str) -> tuple[float, float]:
    """(max, min) of ``column`` over [t_b, t_b + WINDOW_S]."""
    window = frame[(frame.time_s >= t_b) & (frame.time_s <= t_b + WINDOW_S)][column]
    return float(window.max()), float(window.min())


def reproduce(config) -> tuple[pd.DataFrame, pd.DataFrame]:
    saved = cruise_state(config)
    rows, vehicle = [], []
    for level, value in BRAKING_LEVELS.items():
        run_config = dataclasses.replace(
            config, maneuver=dataclasses.replace(config.maneuver, braking_level=value)
        )
        frame = simulate_from(run_config, saved)
        t_b = run_config.maneuver.t_brake_s
        for label, column in SIGNALS.items():
            high, low = peaks(frame, t_b, column)
            first, second = PAPER_MODEL[level][label]
            # The paper's first peak is positive for the trunk, negative for thigh and shank.
            sim_first, sim_second = (high, low) if first > 0 else (low, high)
            rows.append(
                {
                    "level": level,
                    "signal": label,
                    "sim first [rad/s]": sim_first,
                    "paper first [rad/s]": first,
                    "ratio first": sim_first / first,
                    "sim second [rad/s]": sim_second,
                    "paper second [rad/s]": second,
                    "ratio second": sim_second / second,
                }
            )
        metrics = braking_metrics(frame, t_b)
        vehicle.append(
            {
                "level": level,
                "S_b": value,
                "stopping time [s]": metrics["stopping_time_s"],
                "mean decel [m/s^2]": metrics["mean_decel_mps2"],
                "rear lock [s]": metrics["rear_lock_duration_s"],
                "front lock [s]": metrics["front_lock_duration_s"],
            }
        )
    return pd.DataFrame(rows), pd.DataFrame(vehicle)


def markdown(table: pd.DataFrame) -> str:
    def cell(value):
        return f"{value:+.3f}" if isinstance(value, float) and np.isfinite(value) else str(value)

    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", help="simulation config YAML (default: anatomical rider)")
    parser.add_argument("--time-step", type=float, default=None, help="plant time step [s]")
    args = parser.parse_args()
    config = load_config(args.config)
    config.model.rider = "anatomical"
    if args.time_step:
        config.numerics.time_step_s = args.time_step
    start = time.perf_counter()
    body, vehicle = reproduce(config)
    print(f"time step {config.numerics.time_step_s} s, wall {time.perf_counter() - start:.1f} s")
    print(markdown(body))
    print()
    print(markdown(vehicle))


if __name__ == "__main__":
    main()
