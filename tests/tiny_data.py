"""A tiny measured data set and the input files of the command-line and fault tests.

Two short runs (medium and heavy braking, lumped-rider truth, 12 s each) written by the virtual
rig in about a second, a matching model, one tuning parameter and a two-run sweep spec.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from scooter_drake.config import SimulationConfig, dump_config
from scooter_drake.parameters import Parameter, ParameterSet
from scooter_drake.runs.rig import RigConfig, run_rig

SIGNALS = ("ax_deck_mps2", "omega_rear_radps")
SHORT_MANEUVER = {
    "standstill_s": 1.0,
    "throttle_ramp_s": 2.0,
    "acceleration_s": 9.0,
    "braking_s": 2.0,
}


def short_lumped() -> SimulationConfig:
    """The lumped-rider model on the short maneuver (braking onset at 10 s)."""
    config = SimulationConfig()
    for name, value in SHORT_MANEUVER.items():
        setattr(config.maneuver, name, value)
    return config


def write_dataset(folder: Path, levels=("medium", "heavy")) -> Path:
    """The rig's data set of one run per level, truth with a weaker rear brake (24 N m)."""
    truth = short_lumped()
    truth.powertrain.rear_brake_torque_Nm = 24.0
    run_rig(RigConfig(truth=truth, levels=levels, repetitions=1, seed=3), folder, progress=False)
    return folder


def rear_brake() -> ParameterSet:
    return ParameterSet(
        [
            Parameter(
                name="rear_brake_Nm",
                path="powertrain.rear_brake_torque_Nm",
                lower=10.0,
                upper=40.0,
                initial=30.0,
                unit="N m",
            )
        ]
    )


def write_inputs(folder: Path) -> dict[str, Path]:
    """``model`` (short lumped config), ``parameters`` (the rear brake torque) and ``spec`` (two
    braking levels of the short maneuver) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / "model.yaml"
    model.write_text(dump_config(short_lumped()))
    parameters = folder / "parameters.yaml"
    rear_brake().to_yaml(parameters)
    spec = folder / "spec.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "base": {"maneuver": {**SHORT_MANEUVER, "standstill_s": 0.5}},
                "parameters": [{"name": "braking_level", "values": [0.5, 1.0]}],
                "metrics": ["stopping_distance_m", "stopping_time_s"],
            },
            sort_keys=False,
        )
    )
    return {"model": model, "parameters": parameters, "spec": spec}
