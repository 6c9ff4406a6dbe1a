"""Closing the loop on rig data with an undeclared effect (anatomical rider, body signals).

The truth of a 3 x 3 virtual campaign contains an effect the fitting model does not declare
(or none: the null control); the sensors add noise; biases and the run-to-run variation of the
lever and of the cruise speed are off, so the right model's residual is the sensor noise.
``scooter-drake diagnose``'s function then fits every candidate and writes its report.

    python experiments/diagnosis_proofs.py gyro|drag|brake|null [--out DIR] [--max-effects N]
"""

import argparse
import dataclasses
import time
from pathlib import Path

import pandas as pd

from scooter_drake.diagnosis.report import diagnose
from scooter_drake.runs.rig import RigConfig, anatomical_truth, run_rig
from scooter_drake.runs.sensors import (
    RunVariation,
    SensorConfig,
    ahrs_accelerometer,
    opal_gyroscope,
)

CASES = {
    "gyro": {"gyro_bias": {"trunk_y_radps": 0.02, "thigh_z_radps": 0.0, "shank_z_radps": -0.015}},
    "drag": {"aero_drag": {"cda_m2": 0.6}},
    "brake": {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}},
    "null": {},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("case", choices=sorted(CASES))
    parser.add_argument("--out", type=Path, default=Path("diagnosis_proofs"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--max-effects", type=int, default=1, help="forward-selection steps")
    args = parser.parse_args()
    truth = anatomical_truth()
    truth.effects = CASES[args.case]
    sensors = SensorConfig(
        accelerometer=dataclasses.replace(ahrs_accelerometer(), bias=0.0, bias_sd=0.0),
        gyroscope=dataclasses.replace(opal_gyroscope(), bias=0.0, bias_sd=0.0),
    )
    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    data = args.out / args.case / "data"
    start = time.perf_counter()
    if not (data / "heavy_3.csv").exists():
        rig = RigConfig(truth=truth, seed=21, sensors=sensors, variation=variation)
        run_rig(rig, data, workers=args.workers, progress=False)
    print(f"rig: {time.perf_counter() - start:.0f} s", flush=True)
    result = diagnose(
        data, args.out / args.case / "report", model=anatomical_truth(), workers=args.workers,
        overwrite=True, max_effects=args.max_effects,
    )  # fmt: skip
    with pd.option_context("display.width", 250, "display.max_colwidth", 90):
        for table in result.tables:
            print(table.to_string())
        if result.deletion is not None:
            print(result.deletion.to_string())
        print(result.before["totals"].to_string())
        print(result.after["totals"].to_string())
    for law in result.laws:
        print(law.describe())
    print(f"injected: {CASES[args.case] or 'nothing'}; chosen: {result.chosen}")
    print(f"augmented effects: {result.augmented.effects}")
    print(f"diagnose wall time {result.wall_time_s:.0f} s")


if __name__ == "__main__":
    main()
