"""A brake lag fitted with a Gaussian or a Student-t discrepancy per likelihood cell (session 13).

Under the compliant-lumbar rider truth (scatter on, diagnosed with the lumped rider) the brake
lag of 40 + 80 ms was fitted at 9.7 + 98 ms. The fit objective there is rough: one wheel-speed
sample at the edge of a lock moves a cell at the noise by hundreds in J, and BOBYQA stops in a
pocket. This study fits the same candidate with each cell likelihood, on three campaigns:

- ``lumbar``: the anatomical rider with a compliant lumbar joint, default variation (scatter
  and sensor biases on), 3 repetitions per level, rig seed 11 (tests/test_diagnosis_real.py);
- ``scatter``: the lumped rider as the truth, default variation, the same seed;
- ``controlled``: the lumped rider, sensor noise only (no biases, no scatter), one run per level.

    python experiments/likelihood_tails.py [--cases lumbar scatter controlled] [--nu 4 10 30]
        [--data DIR]   # a folder per case from an earlier run (DIR/<case>), else generated

It prints one line per case and likelihood: the fitted dead time and time constant [ms], their
marginal deviations, the evaluations and the wall time.
"""

import argparse
import dataclasses
import time
from pathlib import Path

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.attribution import EffectModel, effect_parameters, fit_candidate
from scooter_drake.diagnosis.effect_model import DEFAULT_SIGNALS
from scooter_drake.diagnosis.report import _prepare_campaign  # the diagnosis' own preparation
from scooter_drake.runs.io import read_dataset
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.runs.sensors import (
    RunVariation,
    SensorConfig,
    ahrs_accelerometer,
    opal_gyroscope,
)

BRAKE = {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}}
LUMBAR = {"lumbar_compliance": {"compliance_rad_per_Nm": 0.0281, "damping_ratio": 0.7}}


def short() -> SimulationConfig:
    """2 s standstill, 2 s throttle ramp, 10 s acceleration, 3 s braking (lumped rider)."""
    config = SimulationConfig()
    config.maneuver.standstill_s = 2.0
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 10.0
    config.maneuver.braking_s = 3.0
    return config


def rig(case: str) -> RigConfig:
    truth = short()
    truth.effects = dict(BRAKE)
    if case == "lumbar":
        truth.model.rider = "anatomical"
        truth.effects = {**LUMBAR, **BRAKE}
    if case != "controlled":
        return RigConfig(truth=truth, repetitions=3, seed=11)
    sensors = SensorConfig(
        accelerometer=dataclasses.replace(ahrs_accelerometer(), bias=0.0, bias_sd=0.0),
        gyroscope=dataclasses.replace(opal_gyroscope(), bias=0.0, bias_sd=0.0),
    )
    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    return RigConfig(truth=truth, repetitions=1, seed=11, sensors=sensors, variation=variation)


def fit(folder: Path, nu: float | None) -> str:
    model = short()
    campaign = _prepare_campaign(read_dataset(folder), model, list(DEFAULT_SIGNALS), None,
                                 "auto", True)  # fmt: skip
    candidate = EffectModel(model, ("brake_actuation",), effect_parameters(["brake_actuation"]),
                            tuple(campaign.fit), campaign.noise, tuple(campaign.signals),
                            tails_nu=nu)  # fmt: skip
    candidate.speed_factor = dict(campaign.speed_factor or {})
    candidate.prepare(campaign.fit)
    start = time.perf_counter()
    result = fit_candidate(candidate, (), max_evaluations=40)
    (dead, lag), (s_dead, s_lag) = 1e3 * result.x, 1e3 * result.uncertainty
    return (
        f"{dead:6.1f} +/- {s_dead:4.1f} ms, {lag:6.1f} +/- {s_lag:4.1f} ms, "
        f"{result.evaluations} evaluations, {time.perf_counter() - start:.0f} s"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["lumbar", "scatter", "controlled"])
    parser.add_argument("--nu", nargs="+", type=float, default=[4.0, 10.0, 30.0])
    parser.add_argument("--data", type=Path, default=Path("likelihood_tails_data"))
    args = parser.parse_args()
    for case in args.cases:
        folder = args.data / case
        if not (folder.is_dir() and any(folder.glob("*.csv"))):
            print(f"{case}: generating the campaign in {folder}", flush=True)
            run_rig(rig(case), folder, progress=True)
        for nu in [None, *args.nu]:
            label = "Gaussian" if nu is None else f"Student-t nu = {nu:g}"
            print(f"{case:10s} {label:20s} {fit(folder, nu)}", flush=True)


if __name__ == "__main__":
    main()
