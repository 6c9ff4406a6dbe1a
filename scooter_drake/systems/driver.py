"""The rider's commands: accelerator roller S_a and brake lever S_b over the maneuver.

Vella et al. (2026) section 2.3, Fig. 5: standstill (S_a = S_b = 0) to let the system settle;
acceleration with S_a ramping to 1 and held, until the scooter reaches its 25 km/h cut-off and
the rider settles; at t_b the rider releases the throttle and S_b steps to the braking level
(heavy 1, medium 0.5, light 0.2); braking lasts until the end.

The profile is a piecewise-linear trajectory played by Drake's C++ ``TrajectorySource``; the
steps at t_b are ramps of ``STEP_WIDTH_S`` ending at t_b, so every sample at or after t_b
already holds the braking command, as :func:`commands_at` defines.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

STEP_WIDTH_S = 1e-6  # duration of the command steps at t_b [s], far below any time step


@dataclasses.dataclass
class ManeuverParams:
    """Timing and levels of the braking maneuver. Units in the field names."""

    standstill_s: float = 10.0  # S_a = S_b = 0
    throttle_ramp_s: float = 5.0  # S_a rises linearly from 0 to its level
    acceleration_s: float = 15.0  # whole acceleration phase, ramp included
    braking_s: float = 10.0  # S_b held after t_b
    throttle_level: float = 1.0  # S_a after the ramp
    braking_level: float = 1.0  # S_b after t_b (heavy 1, medium 0.5, light 0.2)

    def __post_init__(self):
        for name in ("standstill_s", "throttle_ramp_s", "acceleration_s", "braking_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"maneuver {name} = {value!r} s: must be a number >= 0")
        if self.throttle_ramp_s > self.acceleration_s:
            raise ValueError(
                f"maneuver throttle_ramp_s = {self.throttle_ramp_s} s is longer than "
                f"acceleration_s = {self.acceleration_s} s"
            )
        if self.acceleration_s <= STEP_WIDTH_S or self.braking_s <= 0:
            raise ValueError("maneuver acceleration_s and braking_s must be > 0")
        for name in ("throttle_level", "braking_level"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 <= value <= 1):
                raise ValueError(f"maneuver {name} = {value!r}: must be in [0, 1]")

    @property
    def t_brake_s(self) -> float:
        """Braking onset t_b [s]."""
        return self.standstill_s + self.acceleration_s

    @property
    def duration_s(self) -> float:
        """End of the maneuver [s]."""
        return self.t_brake_s + self.braking_s


def commands_at(params: ManeuverParams, time_s: float) -> tuple[float, float]:
    """(S_a, S_b) at ``time_s``. At t_b exactly the braking command is already applied."""
    if time_s >= params.t_brake_s:
        return 0.0, params.braking_level
    into_acceleration = time_s - params.standstill_s
    if into_acceleration <= 0.0:
        return 0.0, 0.0
    if params.throttle_ramp_s == 0.0 or into_acceleration >= params.throttle_ramp_s:
        return params.throttle_level, 0.0
    return params.throttle_level * into_acceleration / params.throttle_ramp_s, 0.0


def command_trajectory(params: ManeuverParams) -> PiecewisePolynomial:
    """[S_a, S_b] as a piecewise-linear trajectory over [0, duration] equal to :func:`commands_at`.

    At each phase boundary the command is continuous, or steps within ``STEP_WIDTH_S``: a step
    to the value at the boundary ends at the boundary (at t_b the brake is already on), a step to
    the value after it starts at the boundary (a zero-length throttle ramp).
    """
    keys = sorted(
        {
            0.0,
            params.standstill_s,
            params.standstill_s + params.throttle_ramp_s,
            params.t_brake_s,
            params.duration_s,
        }
    )
    tolerance = 1e-9
    probe = STEP_WIDTH_S / 10.0
    times: list[float] = []
    values: list[tuple[float, float]] = []

    def add(time: float) -> None:
        if not times or time > times[-1] + tolerance:
            times.append(time)
            values.append(commands_at(params, time))

    for key in keys:
        at = np.array(commands_at(params, key))
        left = np.array(commands_at(params, key - probe)) if key > 0 else at
        right = np.array(commands_at(params, key + probe)) if key < params.duration_s else at
        if not np.allclose(left, at, atol=1e-6):
            add(key - STEP_WIDTH_S)  # step ending at the boundary
        add(key)
        if not np.allclose(right, at, atol=1e-6):
            add(key + STEP_WIDTH_S)  # step starting at the boundary
    return PiecewisePolynomial.FirstOrderHold(times, np.array(values).T)


def MakeDriverProfile(params: ManeuverParams) -> TrajectorySource:
    """The command profile as a C++ system.

    Output port ``y0`` (size 2): [throttle, brake], S_a and S_b in [0, 1], functions of time only.
    """
    source = TrajectorySource(command_trajectory(params))
    source.set_name("driver")
    return source
