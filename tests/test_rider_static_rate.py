"""The rider's static term S held between samples (numerics.static_term_period_s, issue 17).

Period 0 is the old path (S in Python at every plant step). A period P > 0 samples S every P and
holds S(q_s) - K q_s in a ZeroOrderHold, while a C++ MatrixGain adds K q at every step (K = dS/dq
at the reference posture): between samples the rider's torque is S(q_s) + K (q - q_s).

Sample instants: at an event time m P Drake steps the plant first (the plant with sampled output
ports updates by an unrestricted update, which precedes discrete updates), then the hold samples
the plant's new state, the one the context shows after ``AdvanceTo(m P + dt)``; the plant's
steps from m P + dt to (m + 1) P use that sample. So a hold at P = dt reproduces the old path.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from scooter_drake.config import NumericsConfig, SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import run, set_initial_state, to_dataframe

DT = 0.002


def _config(period: float, pd: str = "implicit") -> SimulationConfig:
    config = SimulationConfig()
    config.model.rider = "anatomical"
    config.model.rider_pd = pd
    if pd == "explicit":  # explicit PD is stable with the paper's gains only (drake-notes)
        config.model.rider_extra_stiffness_Nm_per_rad = 0.0
        config.model.rider_arm_extra_stiffness_Nm_per_rad = 0.0
    config.numerics.static_term_period_s = period
    # start braking early so that a short run covers standstill, acceleration and braking onset
    config.maneuver.standstill_s = 0.05
    config.maneuver.throttle_ramp_s = 0.05
    config.maneuver.acceleration_s = 0.15
    return config


def _frame(period: float, pd: str = "implicit", end: float = 0.4):
    built = MakeScooterDiagram(_config(period, pd))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    run(built, context, end)
    return built, context, to_dataframe(built, context)


def _rider_actuation(built, context) -> np.ndarray:
    plant = built.plant
    instance = built.systems["rider"].instance
    return plant.get_actuation_input_port(instance).Eval(plant.GetMyContextFromRoot(context))


def test_period_zero_is_the_old_path():
    built, context, frame = _frame(0.0, end=0.1)
    assert "rider_static_term_hold" not in built.systems
    assert "rider_static_term_slope" not in built.systems
    # the rider's torque is S of the current configuration, evaluated in the step (Python)
    controller = built.systems["rider_joint_control"]
    expected = controller.static_torques(built.plant.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(_rider_actuation(built, context), expected)


@pytest.mark.parametrize("pd", ["implicit", "explicit"])
def test_hold_at_every_step_reproduces_the_old_path(pd):
    _, _, old = _frame(0.0, pd)
    built, _, new = _frame(DT, pd)
    assert "rider_static_term_hold" in built.systems
    assert list(new.columns) == list(old.columns) and len(new) == len(old)
    for column in old.columns:
        scale = max(1.0, float(np.max(np.abs(old[column]))))
        np.testing.assert_allclose(new[column], old[column], rtol=0, atol=1e-8 * scale)


def test_held_value_is_S_at_the_samples():
    period = 0.01
    built = MakeScooterDiagram(_config(period))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    plant, systems = built.plant, built.systems
    controller = systems["rider_joint_control"]
    hold, slope = systems["rider_static_term_hold"], systems["rider_static_term_slope"]
    plant_context = plant.GetMyContextFromRoot(context)
    hold_context = hold.GetMyContextFromRoot(context)
    K = slope.D()

    def held_S():  # S(q_s) = held value + K x_s
        return hold_context.get_discrete_state_vector().value() + K @ sample_x

    # initial latch: the first step uses S at the initial state
    sample_x = plant.GetPositionsAndVelocities(plant_context).copy()
    np.testing.assert_allclose(held_S(), controller.static_torques(plant_context), atol=1e-9)
    simulator = Simulator(built.diagram, context)
    simulator.Initialize()
    steps_per_sample = round(period / DT)
    samples = 0
    for k in range(1, 3 * steps_per_sample + 3):
        simulator.AdvanceTo(k * DT)
        x = plant.GetPositionsAndVelocities(plant_context).copy()
        if (k - 1) % steps_per_sample == 0:  # the hold has just sampled this state
            sample_x, sample_S = x, controller.static_torques(plant_context).copy()
            samples += 1
        np.testing.assert_allclose(held_S(), sample_S, rtol=0, atol=1e-9)
        # the rider's torque: S(q_s) + K (q - q_s), the feed-forward of SAP's implicit PD
        np.testing.assert_allclose(
            _rider_actuation(built, context), sample_S + K @ (x - sample_x), rtol=0, atol=1e-9
        )
    assert samples == 4
    # and the held S differs from the current S between samples (the hold does hold)
    assert np.max(np.abs(held_S() - controller.static_torques(plant_context))) > 1e-6


def test_slope_is_dS_dq():
    built = MakeScooterDiagram(_config(0.01))
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    plant, controller = built.plant, built.systems["rider_joint_control"]
    K = built.systems["rider_static_term_slope"].D()[:, : plant.num_positions()]
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context).copy()
    S0 = controller.static_torques(plant_context).copy()
    joint = plant.GetJointByName("right_hip_flexion")
    dq = np.zeros_like(q)
    dq[joint.position_start()] = 1e-3
    plant.SetPositions(plant_context, q + dq)
    change = controller.static_torques(plant_context) - S0
    assert np.max(np.abs(change)) > 1e-3  # S depends on the hip angle
    np.testing.assert_allclose(change, K @ dq, rtol=0, atol=1e-3 * np.max(np.abs(change)))
    # no dependence on the scooter's coordinates (the rider's tree floats)
    deck = plant.GetJointByName("deck_pitch").position_start()
    assert np.all(K[:, deck] == 0.0)


@pytest.mark.parametrize("period", [-0.01, 0.001, 0.2, float("nan")])
def test_period_is_validated(period):
    with pytest.raises(ValueError, match="static_term_period_s"):
        NumericsConfig(time_step_s=DT, static_term_period_s=period)


def test_period_rounds_to_whole_plant_steps():
    """0.1 s at a 3 ms step is 33 steps (0.099 s); at 2 ms 50 steps; 0 stays every step."""
    assert NumericsConfig(time_step_s=0.003, static_term_period_s=0.1).static_term_hold_s() == (
        pytest.approx(0.099)
    )
    assert NumericsConfig(time_step_s=0.002).static_term_hold_s() == pytest.approx(0.1)
    assert NumericsConfig(static_term_period_s=0.0).static_term_hold_s() == 0.0
