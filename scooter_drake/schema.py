"""One schema: the column names and units of runs and simulations, the braking levels and the
thresholds that say "stopped" and "locked".

Every layer reads these from here (the run format, the simulation's DataFrame, the metrics,
the residual phases); nothing else defines them. Units are in the column names' suffixes:
``_s`` seconds, ``_m`` metres, ``_mps`` m/s, ``_mps2`` m/s^2, ``_rad`` radians, ``_radps``
rad/s, ``_N`` newtons, ``_Nm`` newton metres; commands (``throttle``, ``brake``) are
dimensionless in [0, 1].

The simulated DataFrame (:func:`scooter_drake.simulate.simulate`) has these columns; a measured
run (docs/run-format.md) has the measurable subset, :data:`SIGNALS`.

=====================  ======  ==========================================================
column                 unit    meaning
=====================  ======  ==========================================================
time_s                 s       simulated time
throttle, brake        1       accelerator S_a and brake lever S_b commands
speed_mps              m/s     forward speed of the deck frame origin
x_deck_m               m       forward position of the deck frame origin
z_deck_m               m       height of the deck frame origin over the road
pitch_deck_rad         rad     deck pitch about +y (nose down positive)
omega_front_radps      rad/s   front wheel spin relative to the deck (+ rolling forward)
omega_rear_radps       rad/s   rear wheel spin relative to the deck
ax_deck_mps2           m/s^2   deck accelerometer along the deck x axis: specific force
                               (coordinate acceleration minus gravity), so it reads
                               -g sin(pitch) when the deck pitches at rest
az_deck_mps2           m/s^2   the same along the deck z axis (+g at rest on a level road)
fx_front_N, fx_rear_N  N       tyre longitudinal force (+ forward on the scooter)
fz_front_N, fz_rear_N  N       tyre vertical load
slip_front, slip_rear  1       longitudinal slip ratio, Eq. 10 (-1: locked)
gyro_<seg>_<x|y|z>     rad/s   anatomical rider only: virtual gyroscope of segment <seg> in
  _radps                       trunk, upper_arm, forearm, thigh, shank (right side), sensor
                               axes of scooter_drake/systems/imu.py (trunk y, limbs z:
                               medio-lateral)
=====================  ======  ==========================================================
"""

from __future__ import annotations

import math

# -- columns --------------------------------------------------------------------------------
TIME = "time_s"
SEGMENTS = ("trunk", "upper_arm", "forearm", "thigh", "shank")
AXES = ("x", "y", "z")
WHEEL_SIGNALS = ("omega_front_radps", "omega_rear_radps")
DECK_SIGNALS = ("ax_deck_mps2",)
GYRO_SIGNALS = tuple(f"gyro_{s}_{a}_radps" for s in SEGMENTS for a in AXES)
COMMAND_SIGNALS = ("throttle", "brake")
SPEED_SIGNALS = ("speed_mps",)
BODY_SIGNALS = GYRO_SIGNALS
"""Channels recorded by the body acquisition system (IMUs on the rider)."""
VEHICLE_SIGNALS = WHEEL_SIGNALS + DECK_SIGNALS + COMMAND_SIGNALS + SPEED_SIGNALS
"""Channels recorded by the vehicle acquisition system (the time base of a run)."""
SIGNALS = WHEEL_SIGNALS + DECK_SIGNALS + GYRO_SIGNALS + COMMAND_SIGNALS + SPEED_SIGNALS
"""Every known signal column, in canonical order (``time_s`` excluded)."""

# Columns the simulation adds beyond the measured signals (see the table above).
DECK_STATE_SIGNALS = ("x_deck_m", "z_deck_m", "pitch_deck_rad", "az_deck_mps2")
TYRE_SIGNALS = tuple(
    f"{quantity}_{wheel}{unit}"
    for wheel in ("front", "rear")
    for quantity, unit in (("fx", "_N"), ("fz", "_N"), ("slip", ""))
)

# -- braking levels -------------------------------------------------------------------------
BRAKING_LEVELS = {"heavy": 1.0, "medium": 0.5, "light": 0.2}
"""The paper's named braking levels and their lever command S_b [-]."""
LEVELS: tuple[str, ...] = tuple(BRAKING_LEVELS)
"""The named levels, heaviest first (the paper's order of reporting)."""
BRAKING_LEVEL_NAMES = tuple(reversed(LEVELS))
"""Accepted named braking levels, in increasing order of severity."""


def braking_level_value(level: str | float) -> float:
    """S_b for a named level (heavy, medium, light) or a number in [0, 1]."""
    if isinstance(level, str):
        key = level.strip().lower()
        if key in BRAKING_LEVELS:
            return BRAKING_LEVELS[key]
        try:
            level = float(key)
        except ValueError:
            raise ValueError(
                f"braking level {level!r}: expected heavy, medium, light or a number in [0, 1]"
            ) from None
    value = float(level)
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"braking level {level!r}: must be in [0, 1]")
    return value


def level_name(level: float) -> str:
    """The name of a level S_b (``heavy`` for 1.0), or ``S_b=<value>`` for an unnamed one."""
    for name, value in BRAKING_LEVELS.items():
        if value == level:
            return name
    return f"S_b={level:g}"


# -- thresholds -----------------------------------------------------------------------------
STOP_SPEED_MPS = 0.05
"""Below this forward speed the scooter counts as stopped [m/s]."""
LOCK_OMEGA_RADPS = 0.3
"""Below this wheel spin rate a wheel counts as locked [rad/s] ..."""
LOCK_MIN_SPEED_MPS = 0.5
"""... but only while the scooter moves faster than this [m/s] (a wheel near standstill is
slow, not skidding)."""
