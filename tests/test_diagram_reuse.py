"""One built diagram reused across a tuning's evaluations of rider gains (issue 17).

``diagram.with_rider_gains`` gives the implicit PD actuators of a built diagram new gains; a
context created afterwards must simulate exactly as a diagram built from the new config (the
same model, the same arithmetic: equal to the last bit, not to a tolerance). The evaluator does
this only where the parameters are rider gains.
"""

import dataclasses
import pickle

import numpy as np
import pytest

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram, is_rider_gain_path, with_rider_gains
from scooter_drake.evaluation.evaluator import Case, ModelEvaluator
from scooter_drake.parameters import ParameterSet

WINDOW_S = 0.1


def _config() -> SimulationConfig:
    config = SimulationConfig()
    config.model.rider = "anatomical"
    # a short maneuver: braking 0.25 s after the start, its cruise state 0.15 s in
    config.maneuver.standstill_s = 0.05
    config.maneuver.throttle_ramp_s = 0.05
    config.maneuver.acceleration_s = 0.15
    return config


GAINS = ParameterSet(
    [
        {"name": "knee_p", "path": "model.rider_gains.knee_flexion.0", "lower": 0.1, "upper": 60},
        {"name": "hip_d", "path": "model.rider_gains.hip_flexion.1", "lower": 0.001, "upper": 1},
        {
            "name": "legs_k",
            "path": "model.rider_extra_stiffness_Nm_per_rad",
            "lower": 0.0,
            "upper": 200.0,
        },
    ]
)
# Far apart, so that a gain not applied shows in every column of the rider.
X_A = np.array([19.0, 0.30, 40.0])
X_B = np.array([55.0, 0.05, 150.0])


def _evaluator(config: SimulationConfig, parameters=GAINS) -> ModelEvaluator:
    return ModelEvaluator(
        config, parameters, [Case("heavy", 1.0)], window_s=WINDOW_S, lead_s=0.1
    ).prepare()


@pytest.fixture(scope="module")
def frames():
    """Frames at X_A then X_B on one reused diagram, and at X_B on a new build."""
    reused = _evaluator(_config())
    assert reused.reuses_diagrams
    at_a = reused.simulate(X_A)["heavy"]
    diagram = reused.shared_diagram(Case("heavy", 1.0)).diagram
    at_b = reused.simulate(X_B)["heavy"]
    assert reused.shared_diagram(Case("heavy", 1.0)).diagram is diagram  # not rebuilt
    config = _config()
    config.numerics.reuse_between_runs = False
    fresh = ModelEvaluator(config, GAINS, [Case("heavy", 1.0)], window_s=WINDOW_S, lead_s=0.1)
    fresh.cruise_states = reused.cruise_states  # the same cruise: only the diagram differs
    assert not fresh.reuses_diagrams
    at_b_fresh = fresh.simulate(X_B)["heavy"]
    assert len(reused.cruise_states) == 1  # the switch changes no key: one cruise served both
    return at_a, at_b, at_b_fresh


def test_a_reused_diagram_simulates_as_a_new_build(frames):
    at_a, at_b, fresh = frames
    assert list(at_b.columns) == list(fresh.columns) and len(at_b) == len(fresh)
    for column in fresh.columns:
        np.testing.assert_array_equal(at_b[column].to_numpy(), fresh[column].to_numpy(), column)


def test_the_new_gains_act(frames):
    """The comparison above can fail: X_A and X_B move the rider's legs apart."""
    at_a, at_b, _ = frames
    for column in ("gyro_trunk_y_radps", "gyro_thigh_z_radps", "ax_deck_mps2"):
        assert np.max(np.abs(at_b[column] - at_a[column])) > 0.1  # rad/s, m/s^2
    changed = [c for c in at_b.columns if not np.array_equal(at_a[c], at_b[c])]
    assert len(changed) > len(at_b.columns) // 2


def test_only_gain_parameters_reuse_a_diagram():
    assert is_rider_gain_path("model.rider_gains.knee_flexion.0")
    assert is_rider_gain_path("model.rider_extra_damping_s")
    assert not is_rider_gain_path("model.rider_extra_damping_scale")
    assert not is_rider_gain_path("powertrain.front_brake_torque_Nm")
    mixed = ParameterSet(
        [
            *GAINS,
            {"name": "brake", "path": "powertrain.front_brake_torque_Nm", "lower": 1, "upper": 9},
        ]
    )
    assert not ModelEvaluator(_config(), mixed, [Case("heavy", 1.0)]).reuses_diagrams
    lumped = dataclasses.replace(
        _config(), model=dataclasses.replace(_config().model, rider="lumped")
    )
    built = MakeScooterDiagram(lumped)
    assert with_rider_gains(built, lumped) is None


def test_an_effect_that_reads_the_gains_gets_a_new_build():
    config = _config()
    config.effects = {"neuromuscular_delay": {"delay_s": 0.05}}
    built = MakeScooterDiagram(config)
    assert with_rider_gains(built, GAINS.apply(config, X_B)) is None


def test_zero_gains_are_refused_and_change_nothing():
    config = _config()
    built = MakeScooterDiagram(config)
    before = dict(built.systems["rider"].gains)
    config.model.rider_gains["knee_flexion"] = [0.0, 0.0]
    config.model.rider_extra_stiffness_Nm_per_rad = 0.0
    actuators = _actuator_gains(built)
    assert with_rider_gains(built, config) is None
    assert built.systems["rider"].gains == before
    assert _actuator_gains(built) == actuators


def _actuator_gains(built) -> dict:
    from pydrake.multibody.tree import JointActuatorIndex

    plant = built.plant
    out = {}
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.has_controller():
            gains = actuator.get_controller_gains()
            out[actuator.joint().name()] = (gains.p, gains.d)
    return out


def test_a_copy_in_the_same_process_reuses_the_diagram():
    """A worker process unpickles a new copy of the objective with every task: the copies of one
    evaluator share the diagram the process built (a process-wide cache), and the diagram does
    not travel in the pickle."""
    evaluator = _evaluator(_config())
    evaluator.simulate(X_A)
    diagram = evaluator.shared_diagram(Case("heavy", 1.0)).diagram
    text = pickle.dumps(evaluator)
    assert b"ScooterDiagram" not in text
    clone = pickle.loads(text)
    clone.simulate(X_B)
    assert clone.shared_diagram(Case("heavy", 1.0)).diagram is diagram
    # another base model (here: another time step) gets a diagram of its own
    other = _config()
    other.numerics.time_step_s = 0.001
    second = _evaluator(other)
    assert second.shared_diagram(Case("heavy", 1.0)) is None
    second.simulate(X_A)
    assert second.shared_diagram(Case("heavy", 1.0)).diagram is not diagram


def _diagram_in_worker(evaluator) -> tuple[int, bool]:
    """(worker pid, whether this task found a built diagram before simulating)."""
    import os

    found = evaluator.shared_diagram(Case("heavy", 1.0)) is not None
    evaluator.simulate(X_B)
    return os.getpid(), found


def test_tasks_in_one_worker_process_share_the_diagram():
    """The executor pickles the objective with each task: the tasks below arrive in the workers
    as separate copies, and each worker builds the diagram for its first task only."""
    from scooter_drake.executors import make_executor

    evaluator = _evaluator(_config())
    with make_executor(2) as executor:
        results = [
            value for _, value in executor.map_as_completed(_diagram_in_worker, [evaluator] * 4)
        ]
    workers = {pid for pid, _ in results}
    assert sum(found for _, found in results) == len(results) - len(workers)
