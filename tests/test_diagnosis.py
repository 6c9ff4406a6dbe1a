"""Closing the loop on data whose truth is known: lumped-rider rig data, vehicle signals.

The rig's truth has an effect the fitting model does not declare (aerodynamic drag), or none
(null control). The sensors add noise; their biases and the run-to-run variation of the lever
and of the cruise speed are off, so the residual of the right model is the sensor noise.
"""

import dataclasses

import pytest

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.report import diagnose
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.runs.sensors import (
    RunVariation,
    SensorConfig,
    ahrs_accelerometer,
    opal_gyroscope,
)

INJECTED_CDA_M2 = 0.6
CANDIDATES = ["aero_drag", "brake_actuation", "road_friction"]


def short():
    config = SimulationConfig()
    config.maneuver.standstill_s = 2.0
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 10.0
    config.maneuver.braking_s = 3.0
    return config


def controlled_rig(truth, folder):
    sensors = SensorConfig(
        accelerometer=dataclasses.replace(ahrs_accelerometer(), bias=0.0, bias_sd=0.0),
        gyroscope=dataclasses.replace(opal_gyroscope(), bias=0.0, bias_sd=0.0),
    )
    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    rig = RigConfig(truth=truth, repetitions=1, seed=11, sensors=sensors, variation=variation)
    run_rig(rig, folder, progress=False)
    return folder


@pytest.fixture(scope="module")
def drag_diagnosis(tmp_path_factory):
    truth = short()
    truth.effects = {"aero_drag": {"cda_m2": INJECTED_CDA_M2}}
    data = controlled_rig(truth, tmp_path_factory.mktemp("drag_data"))
    out = tmp_path_factory.mktemp("drag_report")
    return diagnose(data, out, model=short(), candidates=CANDIDATES, workers=2, progress=False), out


def test_injected_drag_is_ranked_first_and_sized(drag_diagnosis):
    diagnosis, _ = drag_diagnosis
    top = diagnosis.table.iloc[0]
    assert top["effect"] == "aero_drag" and diagnosis.chosen == "aero_drag"
    fitted = diagnosis.augmented.effects["aero_drag"]["cda_m2"]
    assert fitted == pytest.approx(INJECTED_CDA_M2, rel=0.20)
    assert top["fit error drop [%]"] >= 50.0
    assert top["held-out error drop [%]"] > 0.0


def test_report_files_and_augmented_model(drag_diagnosis):
    from scooter_drake.config import load_config

    diagnosis, out = drag_diagnosis
    text = (out / "report.md").read_text()
    assert "aero_drag" in text and "Chosen" in text
    augmented = load_config(out / "augmented.yaml")  # loadable by simulate / tune / validate
    assert augmented.effects["aero_drag"]["cda_m2"] == pytest.approx(
        diagnosis.augmented.effects["aero_drag"]["cda_m2"]
    )
    errors = diagnosis.after["totals"].set_index("level")["total_eps"]
    before = diagnosis.before["totals"].set_index("level")["total_eps"]
    assert errors.sum() <= before.sum()
    assert (out / "residuals_before_after.png").stat().st_size > 0


def test_null_control_reports_nothing_significant(tmp_path):
    data = controlled_rig(short(), tmp_path / "null_data")
    diagnosis = diagnose(
        data, tmp_path / "null_report", model=short(), candidates=CANDIDATES, workers=2,
        progress=False,
    )  # fmt: skip
    assert not diagnosis.table.significant.any(), diagnosis.table.to_string()
    assert diagnosis.chosen is None
