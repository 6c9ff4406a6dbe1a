"""Closing the loop on data whose truth is known: lumped-rider rig data, vehicle signals.

The rig's truth has an effect the fitting model does not declare (at a realistic size), a pair
of them, or none (null control). The sensors add noise; their biases and the run-to-run
variation of the lever and of the cruise speed are off, so the residual of the right model is
the sensor noise. The runs' metadata give the lever onset (a brake-lever switch), which makes a
brake dead time observable (with detected onsets it is absorbed in the alignment).

Every case offers the diagnosis the same five candidates, among them the ones an injected
effect is most easily confused with (drag, rolling resistance and grade all slow the scooter;
friction and brake lag both change the onset). The expected values are the injected ones.
Four single-effect cases run only with ``-m slow`` (one to two minutes each); their figures
are in docs/results/diagnosis-proofs.md. The default pair (brake lag on a wet road) is offered
three candidates to keep the default run short; the drag + brake pair is offered all five
(``-m slow``).
"""

import dataclasses
import json

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.report import diagnose
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.runs.sensors import (
    RunVariation,
    SensorConfig,
    ahrs_accelerometer,
    opal_gyroscope,
)

CANDIDATES = ["aero_drag", "rolling_resistance", "road_grade", "brake_actuation", "road_friction"]
DRAG = {"aero_drag": {"cda_m2": 0.6}}  # standing rider + scooter: C_d A 0.5-0.7 m^2
BRAKE = {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}}  # cable + caliper
CASES = {
    "drag": DRAG,
    "brake": BRAKE,
    "rolling": {"rolling_resistance": {"crr": 0.015}},  # small solid tyres: 0.01-0.02
    "grade": {"road_grade": {"grade_rad": 0.02}},  # a 2 % slope
    "friction": {"road_friction": {"level": 0.7}},  # a wet road (WET below)
}
SLOW = ("brake", "rolling", "grade", "friction")  # the pair test finds the brake lag too


def short():
    config = SimulationConfig()
    config.maneuver.standstill_s = 2.0
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 10.0
    config.maneuver.braking_s = 3.0
    return config


def controlled_rig(truth, folder, extra_systems=()):
    sensors = SensorConfig(
        accelerometer=dataclasses.replace(ahrs_accelerometer(), bias=0.0, bias_sd=0.0),
        gyroscope=dataclasses.replace(opal_gyroscope(), bias=0.0, bias_sd=0.0),
    )
    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    rig = RigConfig(truth=truth, repetitions=1, seed=11, sensors=sensors, variation=variation)
    run_rig(rig, folder, progress=False, extra_systems=extra_systems)
    return folder


def run_case(tmp_path_factory, effects, candidates=CANDIDATES, **kwargs):
    truth = short()
    truth.effects = effects
    data = controlled_rig(truth, tmp_path_factory.mktemp("data"))
    out = tmp_path_factory.mktemp("report")
    kwargs.setdefault("workers", 2)
    kwargs.setdefault("max_effects", 1)  # one forward step (the pair test takes two)
    result = diagnose(data, out, model=short(), candidates=candidates, progress=False, **kwargs)
    return result, out


_cache = {}


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    def get(name):
        if name not in _cache:
            _cache[name] = run_case(tmp_path_factory, CASES[name])
        return _cache[name]

    return get


def _check_found(diagnosis, effects):
    for name, values in effects.items():
        assert name in diagnosis.chosen, diagnosis.table.to_string()
        for parameter, injected in values.items():
            fitted = diagnosis.augmented.effects[name][parameter]
            assert fitted == pytest.approx(injected, rel=0.20), (name, parameter, fitted)


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in CASES]
)
def test_injected_effect_is_ranked_first_sized_and_improves(case, name):
    diagnosis, _ = case(name)
    top = diagnosis.table.iloc[0]
    (injected,) = CASES[name]
    assert top["effect"] == injected and diagnosis.chosen == (injected,), diagnosis.table
    _check_found(diagnosis, CASES[name])
    assert top["fit error drop [%]"] >= 50.0
    assert top["held-out error drop [%]"] > 0.0
    # the paper's Eq. 4-9 totals on the held-out levels improve too (on the fitting level both
    # are near the noise floor, where peak times scatter: not compared)
    before = diagnosis.before["totals"].set_index("level")["total_eps"]
    after = diagnosis.after["totals"].set_index("level")["total_eps"]
    assert after["medium"] + after["light"] < before["medium"] + before["light"]
    # the right model explains the whole record: every signal and phase at its floor
    assert diagnosis.verdict == "explained" and diagnosis.adequate, diagnosis.record_after
    assert diagnosis.remaining_over_floor <= 2.0 < diagnosis.before_over_floor


WET = {"road_friction": {"level": 0.7}}


@pytest.mark.parametrize(
    ("effects", "candidates"),
    [
        # brake lag on a wet road: both act after the onset, a cheap pair for the default run
        pytest.param({**BRAKE, **WET}, ["aero_drag", "brake_actuation", "road_friction"],
                     id="brake+friction"),
        pytest.param({**DRAG, **BRAKE}, CANDIDATES, id="drag+brake", marks=pytest.mark.slow),
    ],
)  # fmt: skip
def test_pair_of_effects_both_found(tmp_path_factory, effects, candidates):
    diagnosis, out = run_case(tmp_path_factory, effects, candidates=candidates, max_effects=2)
    assert set(diagnosis.chosen) == set(effects), diagnosis.tables
    _check_found(diagnosis, effects)
    assert diagnosis.joint is not None  # refitted together
    assert diagnosis.deletion.significant.all()
    assert "Step 2" in (out / "report.md").read_text()
    assert diagnosis.verdict == "explained", diagnosis.record_after


def test_report_files_and_augmented_model(case):
    from scooter_drake.config import load_config

    diagnosis, out = case("drag")
    text = (out / "report.md").read_text()
    assert "aero_drag" in text and "Chosen" in text
    augmented = load_config(out / "augmented.yaml")  # loadable by simulate / tune / validate
    assert augmented.effects["aero_drag"]["cda_m2"] == pytest.approx(
        diagnosis.augmented.effects["aero_drag"]["cda_m2"]
    )
    assert (out / "residuals_before_after.png").stat().st_size > 0
    assert (out / "residual_laws.csv").stat().st_size > 0
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "explained" and verdict["adequate"] is True
    assert verdict["chosen"] == [
        {"effect": "aero_drag", "parameters": diagnosis.augmented.effects["aero_drag"]}
    ]
    assert verdict["remaining_residual_over_floor"] <= 2.0
    for law in verdict["laws"]:
        assert set(law) >= {"target", "terms", "coefficients", "significant", "interpretation"}
    assert set(verdict["error_by_level"]) == {"heavy", "medium", "light"}
    assert text.startswith("# Diagnosis") and "**Verdict: explained**" in text.split("##")[0]


def test_null_control_reports_nothing_significant(tmp_path_factory):
    diagnosis, _ = run_case(tmp_path_factory, {})
    assert not diagnosis.table.significant.any(), diagnosis.table.to_string()
    assert diagnosis.chosen == ()
    # nor does the data-driven path find a law in any residual
    assert diagnosis.laws and not any(law.significant for law in diagnosis.laws)
    # and the model is adequate: nothing is missing
    assert diagnosis.verdict == "nothing_found" and diagnosis.adequate, diagnosis.record_before


def test_effect_left_out_of_the_library_shows_its_form(tmp_path_factory):
    """Drag injected, aero_drag not offered: the residual force must follow -c v^2 with
    c = rho C_d A / 2 = 1.2 * 0.6 / 2 = 0.36 N/(m/s)^2 (the model's speed is used, so within
    20 %)."""
    diagnosis, out = run_case(
        tmp_path_factory, DRAG, candidates=["brake_actuation", "road_friction"], max_effects=1
    )
    (force,) = [law for law in diagnosis.laws if law.unit == "N"]
    assert force.significant and force.terms in (("v^2",), ("v|v|",)), force.describe()
    assert -force.coef[force.terms[0]] == pytest.approx(0.5 * 1.2 * 0.6, rel=0.20)
    assert "behaves like -" in (out / "report.md").read_text()
    # no offered effect may be taken for it: the residual stays above its floor
    assert diagnosis.verdict != "explained" and not diagnosis.adequate
    assert diagnosis.remaining_over_floor > 2.0


class LeverDrag(LeafSystem):
    """Truth-only effect, outside the library: a retarding force -c S_b v on the deck while
    the lever is pulled (a foot dragged on the rear fender as the rider brakes)."""

    def __init__(self, plant, c_Nspm):
        super().__init__()
        self._c = c_Nspm
        self._iv = plant.GetJointByName("deck_x").velocity_start()
        self._vx = plant.num_positions() + self._iv
        self._nv = plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._commands = self.DeclareVectorInputPort("commands", 2)
        self.DeclareVectorOutputPort("generalized_force", self._nv, self._calc)

    def _calc(self, context, output):
        tau = np.zeros(self._nv)
        brake = self._commands.Eval(context)[1]
        tau[self._iv] = -self._c * brake * self._state.Eval(context)[self._vx]
        output.SetFromVector(tau)


def lever_drag(builder, plant, systems):
    """Rig hook: 5 N s/m, 35 N at 7 m/s with the lever fully pulled (the size of the library's
    drag at 0.6 m^2, 18 N, or a 2 % grade, 17 N)."""
    drag = builder.AddSystem(LeverDrag(plant, 5.0))
    builder.Connect(plant.get_state_output_port(), drag.get_input_port(0))
    builder.Connect(systems["driver"].get_output_port(), drag.get_input_port(1))
    builder.Connect(drag.get_output_port(), plant.get_applied_generalized_force_input_port())


def test_truth_only_effect_is_not_explained_by_a_library_effect(tmp_path_factory):
    """An effect no library file describes, acting only while the lever is pulled: a road
    grade, drag or rolling resistance fitted on the braking window is refuted by the phases
    before it (standstill, acceleration, cruise), and the verdict says a residual remains."""
    data = controlled_rig(short(), tmp_path_factory.mktemp("data"), extra_systems=(lever_drag,))
    out = tmp_path_factory.mktemp("report")
    diagnosis = diagnose(
        data, out, model=short(), candidates=CANDIDATES, progress=False, workers=2, max_effects=1
    )
    assert diagnosis.verdict != "explained" and not diagnosis.adequate
    assert diagnosis.remaining_over_floor > 2.0
    assert "road_grade" not in diagnosis.chosen
    refuted = {r["effect"]: r for r in diagnosis.rejected if r["reason"] == "refuted"}
    assert "road_grade" in refuted, diagnosis.rejected
    assert (
        "standstill" in refuted["road_grade"]["detail"]
        or "cruise" in (refuted["road_grade"]["detail"])
    )
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == diagnosis.verdict and verdict["adequate"] is False
    assert verdict["worst_phase"] == "braking"  # where the lever-gated force acts
