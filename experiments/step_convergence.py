"""Time-step convergence of the anatomical-rider model (as the paper's Table 1 did for ode23t).

One settled cruise state is computed at the finest step; braking (heavy, the most demanding) is
then continued from it at each time step and compared with the finest run over the first
1.5 s of braking: RMS error of each signal relative to the reference's RMS, error of the peaks,
and wall time per simulated second.

    python experiments/step_convergence.py [--steps 0.0005 0.001 0.002 0.005 0.01]
"""

import argparse
import dataclasses
import time

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.simulate import SimulationDivergedError, cruise_state, simulate_from

SIGNALS = (
    "ax_deck_mps2",
    "omega_rear_radps",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)
WINDOW_S = 1.5


def with_step(config: SimulationConfig, step: float) -> SimulationConfig:
    return dataclasses.replace(
        config, numerics=dataclasses.replace(config.numerics, time_step_s=step)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--steps", type=float, nargs="+", default=[0.0005, 0.001, 0.002, 0.005, 0.01]
    )
    args = parser.parse_args()
    steps = sorted(args.steps)
    base = SimulationConfig()
    base.model.rider = "anatomical"
    base.maneuver.braking_s = WINDOW_S + 0.1
    t_b = base.maneuver.t_brake_s
    start = time.perf_counter()
    saved = cruise_state(with_step(base, steps[0]))
    print(f"cruise state at {steps[0]} s step: {time.perf_counter() - start:.1f} s wall")
    runs, walls = {}, {}
    for step in steps:
        start = time.perf_counter()
        try:
            runs[step] = simulate_from(with_step(base, step), saved, strict=False)
        except SimulationDivergedError as err:
            print(f"step {step}: diverged ({err})")
            continue
        walls[step] = (time.perf_counter() - start) / (base.maneuver.duration_s - saved.time_s)
    reference = runs[steps[0]]
    window = (reference.time_s >= t_b) & (reference.time_s <= t_b + WINDOW_S)
    rows = []
    for step, frame in runs.items():
        row = {"time step [s]": step, "wall per simulated s [s]": walls[step]}
        for signal in SIGNALS:
            ref = reference.loc[window, signal].to_numpy()
            sim = np.interp(reference.time_s[window], frame.time_s, frame[signal])
            row[f"{signal} rms err [%]"] = (
                100 * np.sqrt(np.mean((sim - ref) ** 2)) / np.sqrt(np.mean(ref**2))
            )
            peak_ref = ref[np.argmax(np.abs(ref))]
            row[f"{signal} peak err [%]"] = (
                100 * abs(sim[np.argmax(np.abs(sim))] - peak_ref) / abs(peak_ref)
            )
        rows.append(row)
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table.round(3).T.to_string(header=False))


if __name__ == "__main__":
    main()
