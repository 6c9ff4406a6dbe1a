"""The compiled tyre step (systems/tyre_kernel.py) against the Python step it was written from.

Expected values are those of the Python step (``TyreSystem(compiled=False)``: solve_wheel_spin,
with its own hand-calculated tests in tests/test_tyre.py) and of the tyre file's own
coefficients (MagicFormulaLongitudinal.coefficients). The two are the same algorithm, so every
output must agree to the last bits, on the grid of hard states of tests/test_tyre_symbolic.py
(locks, bisections, airborne wheels, standstill) and at other time steps.
"""

import numpy as np
import pytest

from scooter_drake.systems import tyre_kernel
from scooter_drake.systems.tyre import TyreSystem
from tests.test_tyre_symbolic import CASES, DECK, FRONT, LOW_SPEED, REAR, TYRE, grid, state


def systems(low_speed=LOW_SPEED, time_step=0.002):
    kwargs = dict(
        tyre=TYRE, wheels=(FRONT, REAR), deck=DECK, time_step=time_step, low_speed_mps=low_speed
    )
    out = (TyreSystem(**kwargs, compiled=False), TyreSystem(**kwargs, compiled=True))
    return [(system, system.CreateDefaultContext()) for system in out]


def outputs(pair, q, v, commands):
    """[(tyre_forces, axle_torques, generalized_forces)] of (Python, compiled) at one input."""
    out = []
    for system, context in pair:
        system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, v]))
        system.GetInputPort("wheel_torque_commands").FixValue(context, np.asarray(commands, float))
        out.append(
            tuple(
                system.GetOutputPort(name).Eval(context).copy()
                for name in ("tyre_forces", "axle_torques", "generalized_forces")
            )
        )
    return out


def assert_same(pair, q, v, commands, where):
    python, compiled = outputs(pair, q, v, commands)
    for a, b, name in zip(python, compiled, ("tyre_forces", "axle", "tau"), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-12, err_msg=f"{name} {where}")


def test_compiled_step_equals_the_python_step_over_the_grid():
    pair = systems()
    for where, (q, v, commands) in grid():
        assert_same(pair, q, v, commands, where)


@pytest.mark.parametrize("time_step, low_speed", [(0.001, 1.0), (0.005, 4.0)])
def test_compiled_step_equals_the_python_step_at_other_time_steps(time_step, low_speed):
    pair = systems(low_speed, time_step)
    for case in CASES:
        assert_same(pair, *state(case), (case, time_step))


def test_a_held_wheel_stays_exactly_at_zero():
    """Brakes that can hold: the end-of-step spin is 0 exactly, so the absolute spin is the
    deck's pitch rate, bit for bit."""
    q, v, commands = state("locked")
    v[2] = 0.25
    _, compiled = outputs(systems(), q, v, commands)
    forces = compiled[0].reshape(2, 5)
    np.testing.assert_array_equal(forces[:, 3], [0.25, 0.25])
    assert np.all(np.abs(forces[:, 4]) <= 200.0)  # the friction holding it, within capacity


@pytest.mark.parametrize("fz", [1.0, 250.0, 400.0, 812.5, 2000.0])
def test_kernel_coefficients_are_the_tyre_files(fz):
    k = tyre_kernel.pack(TYRE, (FRONT, REAR), DECK)
    np.testing.assert_allclose(
        tyre_kernel.coefficients(k["mf"], fz), TYRE.coefficients(fz), rtol=1e-15, atol=0.0
    )


def test_a_negative_brake_capacity_is_refused():
    q, v, _ = state("braking")
    (system, context) = systems()[1]
    system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, v]))
    system.GetInputPort("wheel_torque_commands").FixValue(context, np.array([0.0, -1.0, 0, 0]))
    with pytest.raises(ValueError, match="brake_capacity = -1.0"):
        system.GetOutputPort("generalized_forces").Eval(context)
