"""Tests of the hub motor and brake characteristic (Vella et al. 2026 Fig. 3) as a Drake system.

Expected torques are hand calculations from the parameters the tests inject or from the documented
defaults (18 N m peak, 500 W, 25 km/h cut-off, 1.5 km/h fade, 0.104 m speedometer radius,
10 N m front and 30 N m rear brake torque at S_b = 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.primitives import SymbolicVectorSystem

from scooter_drake.systems.powertrain import (
    POWERTRAIN_INPUTS,
    POWERTRAIN_OUTPUTS,
    MakePowertrain,
    PowertrainParams,
)

OMEGA_CUT = 25.0 / 3.6 / 0.104  # default cut-off wheel speed, 66.77 rad/s
OMEGA_FADE = (25.0 - 1.5) / 3.6 / 0.104  # start of the linear fade, 62.77 rad/s


class Powertrain:
    def __init__(self, params: PowertrainParams | None = None):
        self.system = MakePowertrain(params or PowertrainParams())
        self.context = self.system.CreateDefaultContext()

    def __call__(self, throttle: float, brake: float, omega: float) -> np.ndarray:
        self.system.get_input_port().FixValue(self.context, [throttle, brake, omega])
        return self.system.get_output_port().Eval(self.context)


@pytest.fixture(scope="module")
def pt() -> Powertrain:
    return Powertrain()


def test_is_a_symbolic_vector_system_with_documented_ports(pt):
    assert isinstance(pt.system, SymbolicVectorSystem)
    assert pt.system.get_input_port().size() == 3 == len(POWERTRAIN_INPUTS)
    assert pt.system.get_output_port().size() == 4 == len(POWERTRAIN_OUTPUTS)
    assert pt.system.num_continuous_states() == 0
    assert pt.system.num_discrete_state_groups() == 0


def test_cutoff_wheel_speed_property():
    assert PowertrainParams().cutoff_wheel_speed_radps == pytest.approx(OMEGA_CUT)
    p = PowertrainParams(cutoff_speed_kmh=20.0, speedometer_radius_m=0.1)
    assert p.cutoff_wheel_speed_radps == pytest.approx(20.0 / 3.6 / 0.1)


@pytest.mark.parametrize("omega", [OMEGA_CUT, OMEGA_CUT + 1e-9, OMEGA_CUT * 1.2, 500.0])
def test_no_motor_torque_at_and_above_cutoff(pt, omega):
    out = pt(1.0, 0.0, omega)
    assert out[0] == 0.0
    assert out[2] == 0.0


@pytest.mark.parametrize("omega", [0.0, 1.0, 10.0, 27.0])
def test_full_peak_torque_at_low_speed(pt, omega):
    # Corner speed P / T_max = 500 / 18 = 27.8 rad/s: below it the torque is T_max.
    assert omega < 500.0 / 18.0
    np.testing.assert_allclose(pt(1.0, 0.0, omega), [18.0, 0.0, 0.0, 0.0], rtol=1e-12)


@pytest.mark.parametrize("omega", [30.0, 40.0, 55.0, 62.0])
def test_power_limited_band(pt, omega):
    assert 500.0 / 18.0 < omega < OMEGA_FADE
    torque = pt(1.0, 0.0, omega)[0]
    assert torque == pytest.approx(500.0 / omega, rel=1e-12)
    assert torque * omega == pytest.approx(500.0)  # constant power


def test_power_limited_hand_value(pt):
    assert pt(1.0, 0.0, 40.0)[0] == pytest.approx(12.5, rel=1e-12)


@pytest.mark.parametrize("fraction", [0.0, 0.25, 0.5, 0.9])
def test_linear_fade_below_cutoff(pt, fraction):
    omega = OMEGA_FADE + fraction * (OMEGA_CUT - OMEGA_FADE)
    expected = (500.0 / omega) * (1.0 - fraction)
    assert pt(1.0, 0.0, omega)[0] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_fade_with_injected_params():
    # No power limit in range (P large), so the fade is a straight line from T_max to 0.
    params = PowertrainParams(
        motor_peak_torque_Nm=20.0,
        motor_peak_power_W=1e6,
        cutoff_speed_kmh=36.0,
        fade_kmh=3.6,
        speedometer_radius_m=0.1,
    )
    pt = Powertrain(params)
    # cut-off 36 km/h / 0.1 m = 100 rad/s, fade starts at 90 rad/s.
    assert pt(1.0, 0.0, 89.0)[0] == pytest.approx(20.0)
    assert pt(1.0, 0.0, 92.5)[0] == pytest.approx(20.0 * 0.75)
    assert pt(1.0, 0.0, 99.0)[0] == pytest.approx(20.0 * 0.1)
    assert pt(1.0, 0.0, 100.0)[0] == 0.0


@pytest.mark.parametrize("throttle", [0.0, 0.2, 0.5, 1.0])
@pytest.mark.parametrize("omega", [5.0, 40.0, 64.0])
def test_torque_scales_with_throttle(pt, throttle, omega):
    full = pt(1.0, 0.0, omega)[0]
    assert full > 0
    assert pt(throttle, 0.0, omega)[0] == pytest.approx(throttle * full, rel=1e-12, abs=1e-15)


def test_throttle_clipped_to_unit_interval(pt):
    assert pt(1.7, 0.0, 5.0)[0] == pytest.approx(18.0)
    assert pt(-0.5, 0.0, 5.0)[0] == 0.0


@pytest.mark.parametrize("brake", [0.0, 0.2, 0.5, 1.0])
def test_brake_capacities_proportional_to_lever(pt, brake):
    out = pt(0.0, brake, 50.0)
    assert out[1] == pytest.approx(10.0 * brake, rel=1e-12)
    assert out[3] == pytest.approx(30.0 * brake, rel=1e-12)
    assert out[0] == 0.0 and out[2] == 0.0


def test_brake_capacities_clipped(pt):
    np.testing.assert_allclose(pt(0.0, 1.6, 10.0)[[1, 3]], [10.0, 30.0])
    np.testing.assert_allclose(pt(0.0, -0.3, 10.0)[[1, 3]], [0.0, 0.0])


def test_brake_capacities_use_injected_params():
    pt = Powertrain(PowertrainParams(front_brake_torque_Nm=4.0, rear_brake_torque_Nm=25.0))
    np.testing.assert_allclose(pt(0.0, 0.4, 10.0)[[1, 3]], [1.6, 10.0])


def test_brake_does_not_cut_motor_torque_by_itself(pt):
    # The two commands are independent outputs (the driver never sets both at once).
    out = pt(1.0, 1.0, 5.0)
    np.testing.assert_allclose(out, [18.0, 10.0, 0.0, 30.0])


@pytest.mark.parametrize(
    "field, value",
    [
        ("motor_peak_torque_Nm", -1.0),
        ("motor_peak_power_W", 0.0),
        ("motor_peak_power_W", -5.0),
        ("cutoff_speed_kmh", 0.0),
        ("fade_kmh", -0.5),
        ("speedometer_radius_m", 0.0),
        ("front_brake_torque_Nm", -10.0),
        ("rear_brake_torque_Nm", math.nan),
        ("motor_peak_torque_Nm", math.inf),
        ("rear_brake_torque_Nm", "30"),
    ],
)
def test_invalid_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PowertrainParams(**{field: value})


def test_fade_must_be_below_cutoff():
    with pytest.raises(ValueError, match="fade_kmh"):
        PowertrainParams(cutoff_speed_kmh=10.0, fade_kmh=10.0)


def test_zero_fade_is_a_hard_cutoff():
    pt = Powertrain(PowertrainParams(fade_kmh=0.0))
    assert pt(1.0, 0.0, 10.0)[0] == pytest.approx(18.0)
    assert pt(1.0, 0.0, 60.0)[0] == pytest.approx(500.0 / 60.0)
    assert pt(1.0, 0.0, OMEGA_CUT)[0] == 0.0
