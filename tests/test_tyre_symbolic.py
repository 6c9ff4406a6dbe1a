"""The tyres built from Drake C++ systems (systems/tyre_symbolic.py) against the Python tyres.

Expected values are the Python tyre system's (systems/tyre.py, an independent implementation of
the same model with its own tests in tests/test_tyre.py), Drake's own Jacobian of the contact
point for the generalized forces, and hand checks of the lock (w = 0 exactly, brake torque =
r Fx of the hand-written Magic Formula in tests/test_tyre.py).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

import scooter_drake.diagram as diagram_module
import scooter_drake.systems.tyre as tyre_module
from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.simulate import SimulationDivergedError, set_initial_state, simulate
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal
from scooter_drake.systems.tyre import DeckIndices, TyreSystem, WheelGeometry
from scooter_drake.systems.tyre_symbolic import DEFAULT_NEWTON_ITERATIONS, SymbolicTyres
from tests.test_tyre import TIR, mf_fx
from tests.truth_rigs import short, viscous

TYRE = MagicFormulaLongitudinal.from_tir(TIR)
# Made-up plant layout (as tests/test_tyre.py): q = [x, z, pitch, spin_front, spin_rear].
DECK = DeckIndices(x=0, z=1, pitch=2, num_positions=5, num_velocities=5)
FRONT = WheelGeometry("front", 0.45, -0.05, 0.011, BodyIndex(3), 3)
REAR = WheelGeometry("rear", -0.40, -0.052, 0.013, BodyIndex(4), 4)
LOW_SPEED = 2.3  # about the layout's implicit low-speed regularisation at 2 ms


def pair(low_speed=LOW_SPEED, time_step=0.002):
    """(the Python step, the C++ chain): the chain was built to reproduce the Python solver."""
    kwargs = dict(
        tyre=TYRE, wheels=(FRONT, REAR), deck=DECK, time_step=time_step, low_speed_mps=low_speed
    )
    systems = (TyreSystem(**kwargs, compiled=False), SymbolicTyres(**kwargs))
    return [(system, system.CreateDefaultContext()) for system in systems]


def evaluate(systems, q, v, commands):
    """[(tyre_forces, axle_torques)] of each system at one input."""
    out = []
    for system, context in systems:
        system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, v]))
        system.GetInputPort("wheel_torque_commands").FixValue(context, np.asarray(commands, float))
        forces = system.GetOutputPort("tyre_forces").Eval(context).copy()
        out.append((forces, system.GetOutputPort("axle_torques").Eval(context).copy()))
    return out


def converged(systems):
    system, context = systems[1]
    return system.GetOutputPort("newton_converged").Eval(context)


# States of the grid: (name, deck z, pitch, forward speed, pitch rate, spin factors, commands);
# spin = factor * speed / 0.104 (rolling is about 1).
CASES = {
    "driving": (0.154, 0.003, 4.0, 0.2, (1.03, 1.0), (15.0, 0.0, 0.0, 0.0)),
    "cruise": (0.155, 0.0, 6.9, 0.0, (1.001, 1.0), (2.0, 0.0, 0.0, 0.0)),
    "braking": (0.154, -0.004, 5.0, -0.4, (0.98, 0.95), (0.0, 10.0, 0.0, 30.0)),
    "light braking": (0.155, -0.003, 6.0, -0.1, (0.995, 0.99), (0.0, 2.0, 0.0, 6.0)),
    "locked": (0.154, -0.02, 4.0, 0.0, (0.0, 0.0), (0.0, 200.0, 0.0, 200.0)),
    "rear locked": (0.156, -0.02, 3.0, 0.3, (0.9, 0.0), (0.0, 10.0, 0.0, 30.0)),
    "airborne": (0.30, 0.0, 3.0, 0.0, (1.2, 0.5), (5.0, 0.0, 0.0, 0.0)),
    "airborne braked": (0.30, 0.0, 3.0, 0.0, (1.2, 0.5), (0.0, 3.0, 0.0, 3.0)),
    "low speed": (0.155, 0.0, 0.3, 0.0, (1.1, 0.8), (3.0, 0.0, 0.0, 1.0)),
    "stopping": (0.155, 0.0, 0.05, 0.0, (1.0, 0.0), (0.0, 5.0, 0.0, 15.0)),
    "standstill": (0.155, 0.0, 0.0, 0.0, (0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    "rolling back": (0.155, 0.0, -0.5, 0.0, (1.0, 1.0), (0.0, 1.0, 0.0, 1.0)),
}


# Perturbations of deck height [m] and speed [m/s] (spins scale with the speed). Some steps of
# "braking" and "low speed" start far from their root in the steep part of the Magic Formula
# (rear Fz 840-1040 N braking hard, the low-speed wheel at 6 m/s^2 of slip): Newton leaves the
# bracket and the Python solver bisects, up to 9 evaluations of h at 2 ms; the C++ path does the
# same bisections.
PERTURBATIONS = tuple(itertools.product((-0.001, 0.0, 0.001), (-0.1, 0.0, 0.3)))


def state(case, dz=0.0, dv=0.0):
    z, pitch, speed, pitch_rate, factors, commands = CASES[case]
    speed += dv
    q = np.array([0.0, z + dz, pitch, 0.3, -0.2])
    v = np.array([speed, -0.02, pitch_rate, *(f * speed / 0.104 for f in factors)])
    return q, v, commands


def grid():
    for case in CASES:
        for dz, dv in PERTURBATIONS:
            yield (case, dz, dv), state(case, dz, dv if CASES[case][2] > 0.1 else 0.0)


def assert_equal_steps(systems, q, v, commands, where):
    (forces_py, axle_py), (forces_sym, axle_sym) = evaluate(systems, q, v, commands)
    assert converged(systems).all(), where
    np.testing.assert_allclose(forces_sym, forces_py, rtol=1e-9, atol=1e-9, err_msg=str(where))
    np.testing.assert_allclose(axle_sym, axle_py, rtol=1e-9, atol=1e-9, err_msg=str(where))


def python_evaluations(monkeypatch, states, low_speed=LOW_SPEED, time_step=0.002):
    """The Python solver's evaluations of h per wheel step over ``states``."""
    counts = []
    newton = tyre_module._safeguarded_newton

    def counted(residual, *args):
        calls = [0]

        def residual_counted(w):
            calls[0] += 1
            return residual(w)

        result = newton(residual_counted, *args)
        counts.append(calls[0])
        return result

    monkeypatch.setattr(tyre_module, "_safeguarded_newton", counted)
    systems = pair(low_speed, time_step)[:1]
    for q, v, commands in states:
        evaluate(systems, q, v, commands)
    monkeypatch.undo()
    return counts


def test_the_stages_cover_the_python_solver_on_the_grid(monkeypatch):
    """The number of Newton stages is chosen from the grid's worst case (N stages and the
    result's check reproduce a step of up to N + 1 evaluations), and the grid needs bisection."""
    counts = python_evaluations(monkeypatch, [s for _, s in grid()])
    assert max(counts) == DEFAULT_NEWTON_ITERATIONS + 1  # 9 at 2 ms


@pytest.mark.parametrize("case", list(CASES))
def test_step_equals_python_over_the_grid(case):
    """Every wheel step of the grid converges and equals the Python step, bisections included."""
    systems = pair()
    for where, (q, v, commands) in grid():
        if where[0] == case:
            assert_equal_steps(systems, q, v, commands, where)


def test_step_equals_python_at_other_time_steps_and_regularisation():
    for time_step, low_speed in ((0.001, 1.0), (0.005, 4.0)):
        systems = pair(low_speed, time_step)
        for case in CASES:
            assert_equal_steps(systems, *state(case), (case, time_step))


def test_held_wheels_are_exactly_locked():
    """Brakes that can hold: w = 0 exactly, omega_abs = pitch rate, brake torque = r Fx."""
    systems = pair()
    q, v, commands = state("locked")
    q[2], v[2] = 0.005, 0.25  # pitch rate: a held wheel turns with the deck
    _, (forces, axle) = evaluate(systems, q, v, commands)
    rows = forces.reshape(2, 5)
    for i, wheel in enumerate((FRONT, REAR)):
        c, s = np.cos(q[2]), np.sin(q[2])
        r_x, r_z = (
            c * wheel.hub_in_deck_x_m + s * wheel.hub_in_deck_z_m,
            (-s * wheel.hub_in_deck_x_m + c * wheel.hub_in_deck_z_m),
        )
        height = q[1] + r_z
        fz = 1.0e5 * (0.108 - height) - 1.0e3 * (v[1] - v[2] * r_x)
        speed = v[0] + v[2] * r_z
        assert fz > 100.0 and rows[i, 1] == pytest.approx(fz, rel=1e-12)
        assert rows[i, 3] == 0.25  # exactly the pitch rate: relative spin exactly zero
        slip = (0.25 * height - speed) / speed
        assert rows[i, 2] == pytest.approx(slip, rel=1e-12)
        assert rows[i, 0] == pytest.approx(mf_fx(slip, fz), rel=1e-9)
        # I * 0 = T_brake - r Fx - I (0 - w0) / dt, w0 = 0: the brake holds r Fx.
        assert rows[i, 4] == pytest.approx(height * rows[i, 0], rel=1e-9)
        assert axle[i] == rows[i, 4]


# Far from the root in a steep Magic Formula: front hub 2.3 cm into the road at 0.3 m/s, the
# wheel at 6x its rolling spin. Newton overshoots from bracket end to bracket end and the Python
# solver bisects (7 evaluations of h); the clamped Newton without bisection did not converge.
BISECTING = (
    np.array([0.0, 0.15523643, 0.04504637, 0.0, 0.0]),
    np.array([0.29743651, 0.26918967, -0.3763371, 1.57390929, 2.85030425]),
    [0.0, 0.0, 0.0, 16.1442994],
)


def test_a_bisecting_python_step_is_reproduced(monkeypatch):
    counts = python_evaluations(monkeypatch, [BISECTING])
    assert counts[0] > 4  # bisections
    assert_equal_steps(pair(), *BISECTING, "bisecting")


def test_a_step_longer_than_the_stages_is_flagged(monkeypatch):
    """With fewer stages than the step needs, the wheel is flagged, not silently wrong."""
    counts = python_evaluations(monkeypatch, [BISECTING])
    kwargs = dict(tyre=TYRE, wheels=(FRONT, REAR), deck=DECK, time_step=0.002)
    short_chain = SymbolicTyres(**kwargs, low_speed_mps=LOW_SPEED, newton_iterations=counts[0] - 2)
    systems = [pair()[0], (short_chain, short_chain.CreateDefaultContext())]
    (forces_py, _), (forces_sym, _) = evaluate(systems, *BISECTING)
    assert list(converged(systems)) == [0.0, 1.0]
    np.testing.assert_allclose(forces_sym[5:], forces_py[5:], rtol=1e-9, atol=1e-9)  # rear
    enough = SymbolicTyres(**kwargs, low_speed_mps=LOW_SPEED, newton_iterations=counts[0] - 1)
    assert_equal_steps([pair()[0], (enough, enough.CreateDefaultContext())], *BISECTING, "N + 1")


def test_a_simulation_with_an_unconverged_step_raises(monkeypatch):
    """The monitor logs every plant step's flags; the run stops at the next divergence check,
    naming the wheel and the time of the first unconverged step."""

    class OneStage(SymbolicTyres):
        def __init__(self, **kwargs):
            super().__init__(**kwargs, newton_iterations=1, evaluate_stages=0)

    monkeypatch.setattr(diagram_module, "SymbolicTyres", OneStage)
    config = short()
    config.numerics.tyre_implementation = "symbolic"
    with pytest.raises(
        SimulationDivergedError,
        match=r"front wheel's spin step did not converge .* 1 Newton stages at t = 0\.\d{4} s",
    ):
        simulate(config)


@pytest.mark.parametrize("path", ["symbolic", "python"])
def test_generalized_forces_are_the_contact_jacobian_transpose(path):
    """The closed-form generalized forces equal J^T F of each contact point, with J Drake's
    translational velocity Jacobian of the tyre body's point at the contact (the Python
    system's also carry the axle torques, on the wheels' spin joints)."""
    config = SimulationConfig()
    config.numerics.tyre_implementation = path
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    set_initial_state(built, context)
    plant = built.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    idx = built.indices
    q = plant.GetPositions(plant_context)
    q[idx.deck_pitch], q[idx.front_spin], q[idx.rear_spin] = 0.005, 1.1, -2.3
    q[idx.deck_z] -= 0.003
    plant.SetPositions(plant_context, q)
    v = np.zeros(plant.num_velocities())
    v[idx.deck_x], v[idx.deck_z], v[idx.deck_pitch] = 5.0, -0.05, 0.3
    v[idx.front_spin], v[idx.rear_spin] = 5.0 / 0.104 * 1.02, 5.0 / 0.104 * 0.97
    plant.SetVelocities(plant_context, v)
    tyres = built.systems["tyres"]
    tyres_context = tyres.GetMyContextFromRoot(context)
    forces = tyres.get_tyre_forces_output_port().Eval(tyres_context).reshape(2, 5)
    tau = tyres.get_generalized_forces_output_port().Eval(tyres_context)
    expected = np.zeros(plant.num_velocities())
    world = plant.world_frame()
    for i, wheel in enumerate(("front", "rear")):
        assert forces[i, 1] > 0 and abs(forces[i, 0]) > 1.0  # loaded and slipping
        tyre_frame = plant.GetBodyByName(f"{wheel}_tyre").body_frame()
        joint = plant.GetJointByName(f"{wheel}_wheel_spin")
        p_DH = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation().reshape(3, 1)
        deck = plant.GetFrameByName("deck")
        p_WH = plant.CalcPointsPositions(plant_context, deck, p_DH, world).ravel()
        radius = min(p_WH[2], TYRE.UNLOADED_RADIUS)
        p_WC = (p_WH - [0.0, 0.0, radius]).reshape(3, 1)
        p_BC = plant.CalcPointsPositions(plant_context, world, p_WC, tyre_frame)
        J = plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, tyre_frame, p_BC, world, world
        )
        expected += J.T @ np.array([forces[i, 0], 0.0, forces[i, 1]])
        if path == "python":
            axle = tyres.get_axle_torques_output_port().Eval(tyres_context)[i]
            expected[joint.velocity_start()] += axle
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)


def compare_runs(config, *, extra_systems=(), rtol=1e-6, paths=("python", "symbolic")):
    """Simulate ``config`` with two tyre paths; every column equal within ``rtol`` of its
    largest magnitude."""
    frames = []
    for path in paths:
        each = dataclasses.replace(
            config, numerics=dataclasses.replace(config.numerics, tyre_implementation=path)
        )
        frames.append(simulate(each, extra_systems=extra_systems))
    old, new = frames
    assert list(old.columns) == list(new.columns) and len(old) == len(new)
    for column in old.columns:
        scale = max(float(old[column].abs().max()), 1e-12)
        worst = float((old[column] - new[column]).abs().max())
        assert worst <= rtol * scale, f"{column}: {worst:.3g} > {rtol} x {scale:.3g}"
    return old, new


@pytest.mark.parametrize("paths", [("python", "symbolic"), ("python_spatial", "python")])
@pytest.mark.parametrize("level", [1.0, 0.2])
def test_short_maneuver_equals_python(level, paths):
    """The C++ tyres against the Python ones, and the Python tyres' compiled step through the
    generalized forces (the default) against the old path (spatial forces, Python step)."""
    config = short()
    config.maneuver.braking_level = level
    old, new = compare_runs(config, paths=paths)
    if level == 1.0:  # the rear wheel locks in heavy braking, on both paths
        assert (new.omega_rear_radps.abs() < 0.05).sum() > 10


def test_effects_and_truth_hooks_act_on_the_symbolic_path():
    """The relaxation effect (which corrects the base tyres' force) and a test rig's truth
    force on the generalized-force input give the same run on both paths."""
    config = short()
    config.maneuver.acceleration_s = 6.0
    config.maneuver.braking_s = 2.0
    config.effects = {"tyre_relaxation": {"sigma_m": 0.1}, "rolling_resistance": {"crr": 0.01}}
    compare_runs(config, extra_systems=(viscous,))
    compare_runs(config, extra_systems=(viscous,), paths=("python_spatial", "python"))


def test_config_refuses_an_unknown_implementation():
    with pytest.raises(ValueError, match="tyre_implementation"):
        dataclasses.replace(SimulationConfig().numerics, tyre_implementation="cpp")
