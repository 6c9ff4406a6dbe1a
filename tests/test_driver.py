"""Tests of the rider's command profile (Vella et al. 2026 section 2.3, Fig. 5).

Paper timing: 10 s standstill, S_a ramping 0 -> 1 over 5 s, acceleration phase of 15 s in all,
braking from t_b = 25 s for 10 s with S_b = 1 / 0.5 / 0.2 (heavy / medium / light).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.primitives import TrajectorySource

from scooter_drake.schema import braking_level_value
from scooter_drake.systems.driver import (
    MakeDriverProfile,
    ManeuverParams,
    commands_at,
)


def source_output(params: ManeuverParams, times) -> np.ndarray:
    """[S_a, S_b] of the TrajectorySource's output port at each time."""
    system = MakeDriverProfile(params)
    context = system.CreateDefaultContext()
    values = []
    for t in times:
        context.SetTime(t)
        values.append(system.get_output_port().Eval(context).copy())
    return np.array(values)


# Paper maneuver, level 0.5 so S_b's value is not confused with S_a = 1: (t, S_a, S_b).
PAPER_POINTS = [
    (0.0, 0.0, 0.0),
    (5.0, 0.0, 0.0),
    (10.0, 0.0, 0.0),  # end of standstill
    (11.0, 0.2, 0.0),
    (12.5, 0.5, 0.0),  # mid-ramp
    (15.0, 1.0, 0.0),  # end of ramp
    (20.0, 1.0, 0.0),
    (24.999, 1.0, 0.0),  # just before t_b
    (25.0, 0.0, 0.5),  # at t_b: already braking
    (25.001, 0.0, 0.5),
    (30.0, 0.0, 0.5),
    (35.0, 0.0, 0.5),  # end
]


@pytest.mark.parametrize("t, s_a, s_b", PAPER_POINTS)
def test_commands_at_phase_boundaries(t, s_a, s_b):
    params = ManeuverParams(braking_level=0.5)
    assert commands_at(params, t) == pytest.approx((s_a, s_b), abs=1e-12)


def test_trajectory_source_matches_hand_values():
    params = ManeuverParams(braking_level=0.5)
    system = MakeDriverProfile(params)
    assert isinstance(system, TrajectorySource)
    assert system.get_output_port().size() == 2
    times = [p[0] for p in PAPER_POINTS]
    expected = np.array([[p[1], p[2]] for p in PAPER_POINTS])
    np.testing.assert_allclose(source_output(params, times), expected, atol=1e-9)


def test_trajectory_source_equals_commands_at_for_heavy_braking():
    params = ManeuverParams()  # heavy, S_b = 1
    times = [0.0, 10.0, 12.5, 15.0, 24.999, 25.0, 35.0]
    got = source_output(params, times)
    expected = np.array([commands_at(params, t) for t in times])
    np.testing.assert_allclose(got, expected, atol=1e-9)
    # At t_b exactly the throttle is released and the brake applied.
    assert got[5, 0] == pytest.approx(0.0, abs=1e-12)
    assert got[5, 1] == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    standstill=st.floats(0.0, 12.0),
    ramp_fraction=st.floats(0.05, 0.95),
    acceleration=st.floats(0.5, 20.0),
    braking=st.floats(0.1, 12.0),
    throttle=st.floats(0.0, 1.0),
    level=st.floats(0.0, 1.0),
    u=st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5),
)
def test_trajectory_source_equals_commands_at_property(
    standstill, ramp_fraction, acceleration, braking, throttle, level, u
):
    params = ManeuverParams(
        standstill_s=standstill,
        throttle_ramp_s=ramp_fraction * acceleration,
        acceleration_s=acceleration,
        braking_s=braking,
        throttle_level=throttle,
        braking_level=level,
    )
    t_b = params.t_brake_s
    # Random times, plus t_b itself; none inside the 1e-6 s step just before t_b.
    times = [x * params.duration_s for x in u if not (t_b - 1e-5 < x * params.duration_s < t_b)]
    times += [t_b, params.duration_s, 0.0]
    got = source_output(params, times)
    expected = np.array([commands_at(params, t) for t in times])
    np.testing.assert_allclose(got, expected, atol=1e-6)


def test_zero_ramp_is_a_throttle_step():
    params = ManeuverParams(throttle_ramp_s=0.0)
    assert commands_at(params, 11.0) == (1.0, 0.0)
    np.testing.assert_allclose(source_output(params, [11.0, 20.0]), [[1.0, 0.0]] * 2, atol=1e-6)


def test_ramp_as_long_as_acceleration_phase():
    params = ManeuverParams(throttle_ramp_s=15.0)
    assert commands_at(params, 17.5) == pytest.approx((0.5, 0.0))
    np.testing.assert_allclose(source_output(params, [17.5]), [[0.5, 0.0]], atol=1e-6)


def test_zero_standstill_starts_ramp_at_once():
    params = ManeuverParams(standstill_s=0.0, throttle_ramp_s=4.0, acceleration_s=8.0)
    assert commands_at(params, 0.0) == (0.0, 0.0)
    assert commands_at(params, 1.0) == pytest.approx((0.25, 0.0))
    np.testing.assert_allclose(source_output(params, [0.0, 1.0, 6.0]), [[0, 0], [0.25, 0], [1, 0]])


def test_throttle_level_scales_ramp():
    params = ManeuverParams(throttle_level=0.6)
    assert commands_at(params, 12.5) == pytest.approx((0.3, 0.0))
    assert commands_at(params, 20.0) == pytest.approx((0.6, 0.0))


def test_times_and_duration():
    params = ManeuverParams()
    assert params.t_brake_s == 25.0
    assert params.duration_s == 35.0
    custom = ManeuverParams(standstill_s=2.0, throttle_ramp_s=1.0, acceleration_s=3.0, braking_s=4)
    assert custom.t_brake_s == 5.0
    assert custom.duration_s == 9.0


@pytest.mark.parametrize(
    "level, value",
    [
        ("heavy", 1.0),
        ("medium", 0.5),
        ("light", 0.2),
        ("  Heavy ", 1.0),
        ("MEDIUM", 0.5),
        ("0.3", 0.3),
        ("1", 1.0),
        ("0", 0.0),
        (0.7, 0.7),
        (1, 1.0),
    ],
)
def test_braking_level_value(level, value):
    assert braking_level_value(level) == value


@pytest.mark.parametrize("level", ["hard", "", "heavy!", "1.5", "-0.1", "nan", "inf"])
def test_braking_level_value_bad_strings(level):
    with pytest.raises(ValueError, match="braking level"):
        braking_level_value(level)


@pytest.mark.parametrize("level", [1.01, -0.2, math.nan, math.inf])
def test_braking_level_value_out_of_range(level):
    with pytest.raises(ValueError, match="braking level"):
        braking_level_value(level)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"standstill_s": -1.0}, "standstill_s"),
        ({"throttle_ramp_s": -0.5}, "throttle_ramp_s"),
        ({"acceleration_s": math.nan}, "acceleration_s"),
        ({"braking_s": -2.0}, "braking_s"),
        ({"braking_s": 0.0}, "braking_s"),
        ({"acceleration_s": 0.0, "throttle_ramp_s": 0.0}, "acceleration_s"),
        ({"throttle_ramp_s": 16.0}, "throttle_ramp_s"),
        ({"throttle_level": 1.5}, "throttle_level"),
        ({"throttle_level": -0.1}, "throttle_level"),
        ({"braking_level": 2.0}, "braking_level"),
        ({"braking_level": math.nan}, "braking_level"),
        ({"standstill_s": "10"}, "standstill_s"),
    ],
)
def test_maneuver_validation(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ManeuverParams(**kwargs)
