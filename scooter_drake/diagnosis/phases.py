"""Maneuver phases of a run or a simulation: standstill, acceleration, cruise, braking onset,
braking, lock and stop.

:func:`phase_labels` labels every sample from the speed [m/s], the throttle [0..1] and the
wheel spin rates [rad/s] around the braking onset ``t_b`` [s]; :class:`PhaseThresholds` holds
the thresholds, whose stop and lock defaults are those of :mod:`scooter_drake.schema`.
Pure numpy / pandas (no Drake).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from scooter_drake.schema import (
    LOCK_MIN_SPEED_MPS,
    LOCK_OMEGA_RADPS,
    STOP_SPEED_MPS,
    TIME,
    WHEEL_SIGNALS,
)

from ._signals import finite_array, finite_scalar, require_columns, smoothed_derivative, time_base

__all__ = ["PHASES", "PhaseThresholds", "phase_labels"]

#: Phase names, in maneuver order (categories of :func:`phase_labels`).
PHASES: tuple[str, ...] = (
    "standstill",
    "acceleration",
    "cruise",
    "braking onset",
    "braking",
    "lock",
    "stop",
)


@dataclass(frozen=True)
class PhaseThresholds:
    """Thresholds of :func:`phase_labels`.

    Parameters
    ----------
    standstill_speed_mps : float
        Before ``t_b``, a sample is *standstill* when ``|v| <`` this [m/s] and the throttle is
        off. Default ``schema.STOP_SPEED_MPS`` = 0.05 m/s (the stop threshold: a walking-pace
        creep is 1 m/s).
    throttle_off : float
        Throttle at or below this counts as off [0..1]. Default 0.01.
    acceleration_mps2 : float
        Before ``t_b``, *acceleration* needs throttle on and the smoothed ``dv/dt`` above this
        [m/s^2]. Default 0.2 m/s^2: the hub motor accelerates at ~1-2 m/s^2, aerodynamic and
        rolling losses at 25 km/h are ~0.2-0.3 m/s^2, so a coast or a speed-limited cruise stays
        below it.
    smoothing_s : float
        Savitzky-Golay window (quadratic) of the speed derivative [s]. Default 0.2 s.
    onset_s : float
        Length of the *braking onset* phase after ``t_b`` [s]. Default 0.3 s (the
        pitch transient of the paper's first braking second; its cost window is 0.5 s).
    lock_omega_radps : float
        After the onset, a wheel with ``|omega| <`` this [rad/s] is locked. Default
        ``schema.LOCK_OMEGA_RADPS`` = 0.3 rad/s (0.03 m/s at r = 0.11 m).
    lock_speed_mps : float
        ... but only while ``|v| >`` this [m/s]; default ``schema.LOCK_MIN_SPEED_MPS`` =
        0.5 m/s (a wheel near standstill is not "locked").
    stop_speed_mps : float
        After ``t_b``, ``|v| <`` this is *stop* [m/s]. Default ``schema.STOP_SPEED_MPS`` =
        0.05 m/s.
    """

    standstill_speed_mps: float = STOP_SPEED_MPS
    throttle_off: float = 0.01
    acceleration_mps2: float = 0.2
    smoothing_s: float = 0.2
    onset_s: float = 0.3
    lock_omega_radps: float = LOCK_OMEGA_RADPS
    lock_speed_mps: float = LOCK_MIN_SPEED_MPS
    stop_speed_mps: float = STOP_SPEED_MPS

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"PhaseThresholds.{name} must be finite and >= 0, got {val!r}")


def phase_labels(
    frame: pd.DataFrame, t_b: float, thresholds: PhaseThresholds | None = None
) -> pd.Series:
    """Maneuver phase of every sample.

    Rules (thresholds: :class:`PhaseThresholds`), in order of precedence:

    after ``t_b`` (``t >= t_b``):
        * **stop** - ``|v| < stop_speed_mps``;
        * **braking onset** - ``t < t_b + onset_s``;
        * **lock** - a wheel ``|omega| < lock_omega_radps`` while ``|v| > lock_speed_mps``
          (needs ``omega_front_radps`` / ``omega_rear_radps``; without them no lock label);
        * **braking** - the rest.
    before ``t_b``:
        * **standstill** - throttle off (``<= throttle_off``) and ``|v| <``
          ``standstill_speed_mps``;
        * **acceleration** - throttle on and the smoothed ``dv/dt > acceleration_mps2``;
        * **cruise** - the rest (steady or slowly varying speed, also a coast).
    Without a ``throttle`` column the throttle conditions are dropped (speed alone decides).

    Parameters
    ----------
    frame : pandas.DataFrame
        ``time_s`` [s], ``speed_mps`` [m/s]; optional ``throttle`` [0..1],
        ``omega_front_radps``, ``omega_rear_radps`` [rad/s]. A simulation, a measured run with
        a speed channel, or :func:`aligned_simulation` (then pass the measured ``t_b``).
    t_b : float
        Braking onset on the frame's time base [s].
    thresholds : PhaseThresholds, optional

    Returns
    -------
    pandas.Series
        Categorical (categories :data:`PHASES`), same index as ``frame``, name ``"phase"``.

    Raises
    ------
    ValueError
        Missing ``time_s`` / ``speed_mps``, NaN, non-increasing time, non-finite ``t_b``.
    """
    th = thresholds or PhaseThresholds()
    require_columns(frame, [TIME, "speed_mps"], "frame")
    t_b = finite_scalar(t_b, "t_b")
    t = time_base(frame[TIME], "time_s")
    v = finite_array(frame["speed_mps"], "speed_mps")
    speed = np.abs(v)
    if "throttle" in frame.columns:
        throttle_on = finite_array(frame["throttle"], "throttle") > th.throttle_off
    else:
        throttle_on = None
    dvdt = smoothed_derivative(t, v, th.smoothing_s)

    labels = np.full(len(t), "cruise", dtype=object)
    before = t < t_b
    still = speed < th.standstill_speed_mps
    accel = dvdt > th.acceleration_mps2
    if throttle_on is not None:
        still &= ~throttle_on
        accel &= throttle_on
    labels[before & accel] = "acceleration"
    labels[before & still] = "standstill"

    after = ~before
    labels[after] = "braking"
    omegas = [c for c in WHEEL_SIGNALS if c in frame.columns]
    if omegas:
        w_min = np.min(np.abs(np.column_stack([finite_array(frame[c], c) for c in omegas])), 1)
        locked = (w_min < th.lock_omega_radps) & (speed > th.lock_speed_mps)
        labels[after & locked] = "lock"
    labels[after & (t < t_b + th.onset_s)] = "braking onset"
    labels[after & (speed < th.stop_speed_mps)] = "stop"
    return pd.Series(
        pd.Categorical(labels, categories=list(PHASES)), index=frame.index, name="phase"
    )
