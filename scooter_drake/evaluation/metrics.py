"""Braking metrics of one run (simulated or measured) from its DataFrame and braking instant.

All inputs follow the shared DataFrame contract (SI column names: ``time_s``, ``speed_mps``,
``x_deck_m``, ``omega_front_radps``, ``omega_rear_radps``, ``ax_deck_mps2``,
``gyro_trunk_y_radps``, ``rider_com_x_rel_deck_m``, ``hand_force_N``, ``foot_slip_m``). Only
``time_s`` and ``speed_mps`` are required by :func:`braking_metrics`; a metric whose column is
absent is reported as NaN (see :data:`OPTIONAL_COLUMNS`). The single-metric functions raise a
``ValueError`` naming the missing column.

Definitions (all times relative to the braking instant ``t_b`` unless stated; the default
thresholds are those of :mod:`scooter_drake.schema`, the filter is
:func:`scooter_drake.runs.processing.butter_lowpass`):

* **stop**: the first crossing, after ``t_b``, of ``speed_mps`` down to ``stop_speed_mps``
  (default 0.05 m/s), located by linear interpolation between samples. Stopping time and
  distance are measured from ``t_b`` to that crossing; if the speed never drops to the
  threshold they are NaN (the run did not stop).
* **distance**: ``x_deck_m(t) - x_deck_m(t_b)`` when ``x_deck_m`` is present, else the
  cumulative trapezoidal integral of ``speed_mps`` from ``t_b``; values between samples are
  linearly interpolated.
* **MFDD** (mean fully developed deceleration, UNECE R78 Annex 3 / ISO 8710 form)::

      d_m = (v_b^2 - v_e^2) / (2 (s_e - s_b)),   v_b = 0.8 v_0,  v_e = 0.1 v_0,

  in SI units (the regulation's km/h-and-metre form divides by ``25.92``); ``v_0`` is the speed
  at ``t_b`` and ``s_b``, ``s_e`` are the distances from ``t_b`` at the first crossings of
  ``v_b`` and ``v_e``.
* **peak deceleration**: ``max(-ax_deck_mps2)`` over ``[t_b, t_stop]`` (to the end of the record
  if the run did not stop) on the raw samples by default; optionally after a zero-phase
  2nd-order Butterworth low-pass (``decel_filter_hz``). The window ends at the stop so that the
  jerk of the final standstill is not counted as braking.
* **wheel lock**: a sample is locked when the wheel spin rate is below ``lock_omega_radps``
  (default 0.3 rad/s) while ``speed_mps`` is above ``lock_min_speed_mps`` (default 0.5 m/s).
  The onset is the time of the first locked sample at or after ``t_b``; the duration is the time
  from the onset to the first following unlocked sample (or to the last sample); the total is
  the sum of all locked episodes after ``t_b``.
* **rider metrics** over ``[t_b, end of record]``: peak ``|gyro_trunk_y_radps|``, maximum of
  ``rider_com_x_rel_deck_m - rider_com_x_rel_deck_m(t_b)``, peak ``hand_force_N`` and maximum
  ``|foot_slip_m - foot_slip_m(t_b)|`` (slip accumulated during braking).
* **pass/fail**: MFDD against :class:`BrakingRequirement` (German eKFV: 3.5 m/s^2 with both
  brakes, 44 % of it for each brake alone).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
import pandas as pd

from scooter_drake.schema import LOCK_MIN_SPEED_MPS, LOCK_OMEGA_RADPS, STOP_SPEED_MPS, TIME

__all__ = [
    "OPTIONAL_COLUMNS",
    "BrakingRequirement",
    "RequirementResult",
    "MetricSettings",
    "braking_metrics",
    "braking_metrics_frame",
    "check_requirement",
    "initial_speed",
    "stopping_point",
    "distance_from_brake",
    "mfdd",
    "peak_deceleration",
    "wheel_lock",
]

Brakes = Literal["both", "front", "rear"]

#: Metric groups computed only when their column is present (else reported as NaN).
OPTIONAL_COLUMNS: dict[str, str] = {
    "peak_decel_mps2": "ax_deck_mps2",
    "front_lock": "omega_front_radps",
    "rear_lock": "omega_rear_radps",
    "peak_trunk_pitch_rate_radps": "gyro_trunk_y_radps",
    "rider_com_forward_m": "rider_com_x_rel_deck_m",
    "peak_hand_force_N": "hand_force_N",
    "foot_slip_m": "foot_slip_m",
}

_WHEEL_COLUMNS = {"front": "omega_front_radps", "rear": "omega_rear_radps"}


@dataclass(frozen=True)
class BrakingRequirement:
    """Minimum mean fully developed deceleration required of the vehicle.

    Attributes
    ----------
    min_decel_mps2 : float
        Requirement with both brakes applied [m/s^2]; German eKFV: 3.5 m/s^2.
    single_brake_fraction : float
        Fraction of ``min_decel_mps2`` required with one brake alone (front or rear); 0.44.
    """

    min_decel_mps2: float = 3.5
    single_brake_fraction: float = 0.44

    def __post_init__(self) -> None:
        if not np.isfinite(self.min_decel_mps2) or self.min_decel_mps2 <= 0.0:
            raise ValueError(f"min_decel_mps2 must be positive, got {self.min_decel_mps2}")
        if not 0.0 < self.single_brake_fraction <= 1.0:
            raise ValueError(
                f"single_brake_fraction must be in (0, 1], got {self.single_brake_fraction}"
            )

    def threshold(self, brakes: str) -> float:
        """Required deceleration [m/s^2] for ``brakes`` in ``{'both', 'front', 'rear'}``."""
        if brakes == "both":
            return float(self.min_decel_mps2)
        if brakes in ("front", "rear"):
            return float(self.min_decel_mps2 * self.single_brake_fraction)
        raise ValueError(f"brakes must be 'both', 'front' or 'rear', got {brakes!r}")


@dataclass(frozen=True)
class RequirementResult:
    """Outcome of :func:`check_requirement`.

    Attributes
    ----------
    brakes : str
        ``'both'``, ``'front'`` or ``'rear'``.
    threshold_mps2 : float
        Required MFDD [m/s^2].
    mfdd_mps2 : float
        Achieved MFDD [m/s^2] (NaN if it could not be computed).
    passes : bool
        ``mfdd_mps2 >= threshold_mps2``; False when the MFDD is NaN.
    """

    brakes: str
    threshold_mps2: float
    mfdd_mps2: float
    passes: bool


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds of :func:`braking_metrics` (defaults: :mod:`scooter_drake.schema`).

    Attributes
    ----------
    stop_speed_mps : float
        Speed below which the vehicle counts as stopped [m/s]; default 0.05.
    lock_omega_radps : float
        Wheel spin rate below which a wheel counts as locked [rad/s]; default 0.3.
    lock_min_speed_mps : float
        Minimum vehicle speed for a slow wheel to count as locked (skidding) [m/s]; default 0.5.
    decel_filter_hz : float or None
        Cut-off [Hz] of the zero-phase low-pass applied to ``ax_deck_mps2`` before the peak;
        None (default) uses the raw samples.
    """

    stop_speed_mps: float = STOP_SPEED_MPS
    lock_omega_radps: float = LOCK_OMEGA_RADPS
    lock_min_speed_mps: float = LOCK_MIN_SPEED_MPS
    decel_filter_hz: float | None = None

    def __post_init__(self) -> None:
        for field in ("stop_speed_mps", "lock_omega_radps", "lock_min_speed_mps"):
            value = getattr(self, field)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"{field} must be finite and >= 0, got {value}")
        if self.decel_filter_hz is not None and not self.decel_filter_hz > 0.0:
            raise ValueError(
                f"decel_filter_hz must be positive or None, got {self.decel_filter_hz}"
            )


# --------------------------------------------------------------------------------------------
# helpers


def _col(df: pd.DataFrame, column: str) -> np.ndarray:
    if column not in df.columns:
        raise ValueError(f"DataFrame has no column {column!r}")
    return df[column].to_numpy(dtype=float)


def _time(df: pd.DataFrame, t_b: float) -> np.ndarray:
    t = _col(df, TIME)
    if t.size < 2:
        raise ValueError(f"{TIME} needs at least 2 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{TIME} contains NaN or inf")
    if np.any(np.diff(t) < 0.0):
        raise ValueError(f"{TIME} must be non-decreasing")
    if not np.isfinite(t_b) or t_b < t[0] or t_b >= t[-1]:
        raise ValueError(f"t_b = {t_b} s is outside the record [{t[0]}, {t[-1]}) s")
    return t


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if np.isnan(values).any():
        raise ValueError(f"{name} contains NaN samples after t_b")
    return values


def _after(t: np.ndarray, values: np.ndarray, t_b: float, name: str) -> tuple:
    """Samples with ``t > t_b`` prefixed by the value interpolated at ``t_b``."""
    keep = t > t_b
    t_a = np.concatenate(([t_b], t[keep]))
    first = np.interp(t_b, t, values)
    v_a = np.concatenate(([first], values[keep]))
    return t_a, _finite(name, v_a)


def _first_crossing_down(t: np.ndarray, v: np.ndarray, level: float) -> float:
    """First time at which ``v`` reaches ``level`` from above (linear interpolation), or NaN."""
    below = np.flatnonzero(v <= level)
    if below.size == 0:
        return float("nan")
    i = int(below[0])
    if i == 0:
        return float(t[0])
    v0, v1 = v[i - 1], v[i]
    frac = (v0 - level) / (v0 - v1)
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


# --------------------------------------------------------------------------------------------
# single metrics


def initial_speed(df: pd.DataFrame, t_b: float) -> float:
    """Speed ``v_0`` at the braking instant [m/s], linearly interpolated at ``t_b``.

    Raises
    ------
    ValueError
        If ``time_s`` or ``speed_mps`` is missing, or ``t_b`` is outside the record.
    """
    t = _time(df, t_b)
    v = _col(df, "speed_mps")
    v0 = float(np.interp(t_b, t, v))
    if not np.isfinite(v0):
        raise ValueError(f"speed_mps is NaN at t_b = {t_b} s")
    return v0


def distance_from_brake(df: pd.DataFrame, t_b: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance travelled since ``t_b`` [m] on the samples after ``t_b``.

    Uses ``x_deck_m - x_deck_m(t_b)`` if ``x_deck_m`` is present, else the cumulative
    trapezoidal integral of ``speed_mps``.

    Returns
    -------
    time_s : numpy.ndarray
        ``t_b`` followed by the sample times after ``t_b`` [s].
    distance_m : numpy.ndarray
        Distance from the position at ``t_b`` [m], starting at 0.

    Raises
    ------
    ValueError
        If ``time_s`` is missing, or neither ``x_deck_m`` nor ``speed_mps`` is present.
    """
    t = _time(df, t_b)
    if "x_deck_m" in df.columns:
        t_a, x_a = _after(t, _col(df, "x_deck_m"), t_b, "x_deck_m")
        return t_a, x_a - x_a[0]
    if "speed_mps" not in df.columns:
        raise ValueError("DataFrame has neither column 'x_deck_m' nor 'speed_mps' for distance")
    t_a, v_a = _after(t, _col(df, "speed_mps"), t_b, "speed_mps")
    s = np.concatenate(([0.0], np.cumsum(0.5 * (v_a[1:] + v_a[:-1]) * np.diff(t_a))))
    return t_a, s


def stopping_point(
    df: pd.DataFrame, t_b: float, stop_speed_mps: float = STOP_SPEED_MPS
) -> tuple[float, float]:
    """Stopping time and distance from ``t_b``.

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s``, ``speed_mps`` and optionally ``x_deck_m``.
    t_b : float
        Braking instant [s].
    stop_speed_mps : float, optional
        Stop threshold [m/s], default :data:`~scooter_drake.schema.STOP_SPEED_MPS` (0.05).

    Returns
    -------
    stopping_time_s, stopping_distance_m : float
        Time [s] and distance [m] from ``t_b`` to the first crossing of ``stop_speed_mps``;
        both NaN if the speed never gets down to it.
    """
    t = _time(df, t_b)
    t_a, v_a = _after(t, _col(df, "speed_mps"), t_b, "speed_mps")
    t_stop = _first_crossing_down(t_a, v_a, stop_speed_mps)
    if not np.isfinite(t_stop):
        return float("nan"), float("nan")
    t_d, s_d = distance_from_brake(df, t_b)
    return t_stop - t_b, float(np.interp(t_stop, t_d, s_d))


def mfdd(df: pd.DataFrame, t_b: float) -> float:
    """Mean fully developed deceleration [m/s^2] (UNECE R78 Annex 3 form, in SI).

    ``d_m = (v_b^2 - v_e^2) / (2 (s_e - s_b))`` with ``v_b = 0.8 v_0`` and ``v_e = 0.1 v_0``;
    ``s_b`` and ``s_e`` are the distances from ``t_b`` at the first crossings of ``v_b`` and
    ``v_e``. Equivalent to the regulation's ``(v_b^2 - v_e^2) / (25.92 (s_e - s_b))`` with
    speeds in km/h.

    Returns
    -------
    float
        MFDD [m/s^2]; NaN if the speed does not fall to ``0.1 v_0`` in the record or
        ``v_0 <= 0``.
    """
    v0 = initial_speed(df, t_b)
    if v0 <= 0.0:
        return float("nan")
    t = _time(df, t_b)
    t_a, v_a = _after(t, _col(df, "speed_mps"), t_b, "speed_mps")
    v_b, v_e = 0.8 * v0, 0.1 * v0
    t_vb = _first_crossing_down(t_a, v_a, v_b)
    t_ve = _first_crossing_down(t_a, v_a, v_e)
    if not (np.isfinite(t_vb) and np.isfinite(t_ve)):
        return float("nan")
    t_d, s_d = distance_from_brake(df, t_b)
    ds = float(np.interp(t_ve, t_d, s_d) - np.interp(t_vb, t_d, s_d))
    if ds <= 0.0:
        return float("nan")
    return (v_b**2 - v_e**2) / (2.0 * ds)


#: Order of the zero-phase Butterworth low-pass of ``ax_deck_mps2`` (``decel_filter_hz``).
_DECEL_FILTER_ORDER = 2


def peak_deceleration(
    df: pd.DataFrame,
    t_b: float,
    t_end: float | None = None,
    filter_hz: float | None = None,
) -> float:
    """Peak deceleration ``max(-ax_deck_mps2)`` over ``[t_b, t_end]`` [m/s^2].

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s`` and ``ax_deck_mps2`` (forward positive).
    t_b : float
        Braking instant [s].
    t_end : float or None, optional
        End of the window [s]; None for the end of the record.
    filter_hz : float or None, optional
        Cut-off [Hz] of a zero-phase 2nd-order Butterworth low-pass applied to the whole
        record before taking the peak (assumes near-uniform sampling); None for raw samples.

    Returns
    -------
    float
        Positive for a decelerating vehicle.
    """
    t = _time(df, t_b)
    ax = _col(df, "ax_deck_mps2")
    if filter_hz is not None:
        if np.isnan(ax).any():
            raise ValueError("ax_deck_mps2 contains NaN; cannot filter")
        # Imported here: scipy.signal (slow to import) is needed only to filter.
        from scooter_drake.runs.processing import butter_lowpass

        dt = float(np.median(np.diff(t)))
        if dt <= 0.0:
            raise ValueError(f"{TIME} must be increasing to filter ax_deck_mps2")
        ax = butter_lowpass(
            ax,
            1.0 / dt,
            filter_hz,
            _DECEL_FILTER_ORDER,
            cutoff_name="decel_filter_hz",
            signal_name="ax_deck_mps2",
        )
    t_a, ax_a = _after(t, ax, t_b, "ax_deck_mps2")
    if t_end is not None:
        ax_a = ax_a[t_a <= t_end]
    return float(np.max(-ax_a))


def wheel_lock(
    df: pd.DataFrame,
    t_b: float,
    wheel: str,
    lock_omega_radps: float = LOCK_OMEGA_RADPS,
    lock_min_speed_mps: float = LOCK_MIN_SPEED_MPS,
) -> tuple[float, float, float]:
    """Lock onset, first-lock duration and total lock time of one wheel after ``t_b``.

    A sample at or after ``t_b`` is locked when ``|omega| < lock_omega_radps`` while
    ``speed_mps > lock_min_speed_mps`` (sample-based, no interpolation).

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s``, ``speed_mps`` and ``omega_<wheel>_radps``.
    t_b : float
        Braking instant [s].
    wheel : {'front', 'rear'}
        Which wheel.
    lock_omega_radps, lock_min_speed_mps : float, optional
        Thresholds [rad/s], [m/s]; defaults from :mod:`scooter_drake.schema`.

    Returns
    -------
    onset_s : float
        Time of the first locked sample relative to ``t_b`` [s]; NaN if the wheel never locks.
    duration_s : float
        From the onset to the first following unlocked sample (or the last sample) [s]; 0 if
        no lock.
    total_s : float
        Sum of the durations of all lock episodes after ``t_b`` [s].
    """
    if wheel not in _WHEEL_COLUMNS:
        raise ValueError(f"wheel must be 'front' or 'rear', got {wheel!r}")
    t = _time(df, t_b)
    omega = _col(df, _WHEEL_COLUMNS[wheel])
    v = _col(df, "speed_mps")
    keep = t >= t_b
    t_k, om_k, v_k = t[keep], omega[keep], v[keep]
    _finite(_WHEEL_COLUMNS[wheel], om_k)
    _finite("speed_mps", v_k)
    locked = (np.abs(om_k) < lock_omega_radps) & (v_k > lock_min_speed_mps)
    if not locked.any():
        return float("nan"), 0.0, 0.0
    # Episode boundaries: starts where locked turns on, ends at the first unlocked sample.
    edges = np.diff(np.concatenate(([0], locked.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)  # index of first unlocked sample (may be len)
    end_times = np.where(ends < t_k.size, t_k[np.minimum(ends, t_k.size - 1)], t_k[-1])
    durations = end_times - t_k[starts]
    return float(t_k[starts[0]] - t_b), float(durations[0]), float(durations.sum())


def check_requirement(
    mfdd_mps2: float, brakes: str = "both", requirement: BrakingRequirement | None = None
) -> RequirementResult:
    """Pass/fail of an achieved MFDD against a :class:`BrakingRequirement`.

    Parameters
    ----------
    mfdd_mps2 : float
        Achieved mean fully developed deceleration [m/s^2].
    brakes : {'both', 'front', 'rear'}
        Brakes used in the run; one brake alone is held to ``single_brake_fraction`` of the
        requirement.
    requirement : BrakingRequirement or None
        Default: German eKFV, 3.5 m/s^2 and 44 %.

    Returns
    -------
    RequirementResult
    """
    req = BrakingRequirement() if requirement is None else requirement
    thr = req.threshold(brakes)
    value = float(mfdd_mps2)
    passes = bool(np.isfinite(value) and value >= thr)
    return RequirementResult(brakes=brakes, threshold_mps2=thr, mfdd_mps2=value, passes=passes)


# --------------------------------------------------------------------------------------------
# all metrics


#: Rider metrics over ``[t_b, end of record]``: the reduction of each column's samples.
_RIDER_METRICS = {
    "peak_trunk_pitch_rate_radps": lambda x: np.max(np.abs(x)),
    "rider_com_forward_m": lambda x: np.max(x - x[0]),
    "peak_hand_force_N": np.max,
    "foot_slip_m": lambda x: np.max(np.abs(x - x[0])),
}


def _stop_metrics(df: pd.DataFrame, t_b: float, cfg: MetricSettings) -> dict[str, float | bool]:
    """Initial speed, stop, mean deceleration, MFDD and (windowed to the stop) peak decel."""
    nan = float("nan")
    v0 = initial_speed(df, t_b)
    t_stop_rel, s_stop = stopping_point(df, t_b, cfg.stop_speed_mps)
    stopped = bool(np.isfinite(t_stop_rel))
    out: dict[str, float | bool] = {
        "initial_speed_mps": v0,
        "stopped": stopped,
        "stopping_time_s": t_stop_rel,
        "stopping_distance_m": s_stop,
        "mean_decel_mps2": v0 / t_stop_rel if stopped and t_stop_rel > 0.0 else nan,
        "mfdd_mps2": mfdd(df, t_b),
        "peak_decel_mps2": nan,
    }
    if OPTIONAL_COLUMNS["peak_decel_mps2"] in df.columns:
        t_end = t_b + t_stop_rel if stopped else None
        out["peak_decel_mps2"] = peak_deceleration(df, t_b, t_end, cfg.decel_filter_hz)
    return out


def _lock_metrics(df: pd.DataFrame, t_b: float, cfg: MetricSettings) -> dict[str, float]:
    """Onset, first duration and total lock time of each wheel (NaN without its column)."""
    out: dict[str, float] = {}
    for wheel, column in _WHEEL_COLUMNS.items():
        values = (float("nan"),) * 3
        if column in df.columns:
            values = wheel_lock(df, t_b, wheel, cfg.lock_omega_radps, cfg.lock_min_speed_mps)
        for part, value in zip(("onset", "duration", "total"), values, strict=True):
            out[f"{wheel}_lock_{part}_s"] = value
    return out


def _rider_metrics(df: pd.DataFrame, t: np.ndarray, t_b: float) -> dict[str, float]:
    """:data:`_RIDER_METRICS` of the columns present, NaN for the others."""
    out = dict.fromkeys(_RIDER_METRICS, float("nan"))
    for metric, reduce in _RIDER_METRICS.items():
        column = OPTIONAL_COLUMNS[metric]
        if column in df.columns:
            _, x_a = _after(t, _col(df, column), t_b, column)
            out[metric] = float(reduce(x_a))
    return out


def braking_metrics(
    df: pd.DataFrame,
    t_b: float,
    brakes: str = "both",
    *,
    settings: MetricSettings | None = None,
    requirement: BrakingRequirement | None = None,
) -> dict[str, float | bool | str]:
    """All braking metrics of one run.

    Parameters
    ----------
    df : pandas.DataFrame
        Run in the shared column contract; ``time_s`` and ``speed_mps`` are required, the
        other columns are optional (see :data:`OPTIONAL_COLUMNS`).
    t_b : float
        Braking instant [s].
    brakes : {'both', 'front', 'rear'}
        Brakes used, for the pass/fail threshold.
    settings : MetricSettings or None
        Thresholds; default :class:`MetricSettings()`.
    requirement : BrakingRequirement or None
        Deceleration requirement; default German eKFV.

    Returns
    -------
    dict
        Keys: ``t_b_s``, ``initial_speed_mps``, ``stopped``, ``stopping_time_s``,
        ``stopping_distance_m``, ``mean_decel_mps2`` (``v_0 / stopping_time``), ``mfdd_mps2``,
        ``peak_decel_mps2``, ``front_lock_onset_s``, ``front_lock_duration_s``,
        ``front_lock_total_s``, ``rear_lock_onset_s``, ``rear_lock_duration_s``,
        ``rear_lock_total_s``, ``peak_trunk_pitch_rate_radps``, ``rider_com_forward_m``,
        ``peak_hand_force_N``, ``foot_slip_m``, ``brakes``, ``min_decel_threshold_mps2``,
        ``passes_min_decel``. Metrics whose column is absent are NaN.

    Raises
    ------
    ValueError
        If ``time_s`` or ``speed_mps`` is missing, ``t_b`` lies outside the record, or
        ``brakes`` is not one of the three values.
    """
    cfg = MetricSettings() if settings is None else settings
    req = BrakingRequirement() if requirement is None else requirement
    req.threshold(brakes)  # validates ``brakes`` before any work
    t = _time(df, t_b)
    _col(df, "speed_mps")
    out: dict[str, float | bool | str] = {"t_b_s": float(t_b)}
    out.update(_stop_metrics(df, t_b, cfg))
    out.update(_lock_metrics(df, t_b, cfg))
    out.update(_rider_metrics(df, t, t_b))
    res = check_requirement(out["mfdd_mps2"], brakes, req)
    out["brakes"] = brakes
    out["min_decel_threshold_mps2"] = res.threshold_mps2
    out["passes_min_decel"] = res.passes
    return out


def braking_metrics_frame(
    df: pd.DataFrame,
    t_b: float,
    brakes: str = "both",
    *,
    settings: MetricSettings | None = None,
    requirement: BrakingRequirement | None = None,
    **labels: object,
) -> pd.DataFrame:
    """:func:`braking_metrics` as a one-row DataFrame.

    Extra keyword ``labels`` (e.g. ``run="heavy_1"``) are prepended as columns so that rows of
    several runs can be concatenated. Settings are appended as columns prefixed ``setting_``.
    """
    row: dict[str, object] = dict(labels)
    row.update(braking_metrics(df, t_b, brakes, settings=settings, requirement=requirement))
    cfg = MetricSettings() if settings is None else settings
    row.update({f"setting_{k}": v for k, v in asdict(cfg).items()})
    return pd.DataFrame([row])
