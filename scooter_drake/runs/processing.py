"""Signal processing of runs: zero-phase low-pass, braking-onset detection, trimming, alignment.

All functions take a run-format DataFrame (``time_s`` [s] plus SI signal columns) and return a
new object; inputs are never modified.

Braking onset (:func:`detect_braking_onset`)
-------------------------------------------
Methods:

``"brake"``
    First rising edge of the ``brake`` command: the first sample above
    ``brake_threshold``, linearly interpolated with the previous one.  For a sampled 0->1
    step the error is below one sample period (5 ms at 200 Hz).
``"ax"``
    From ``ax_deck_mps2`` (vehicle system; no filtering needed).  (1) Baseline ``b0`` =
    median of the first ``baseline_s``; braking plateau = minimum of the 0.2 s moving
    median; braking must be deeper than ``min_drop_sigma`` noise sd.  (2) Coarse time
    ``t_c``: the 50 ms moving median falls below the midpoint between baseline and
    plateau (robust to spikes and noise).  (3) Refined cruise baseline ``b`` and noise sd
    ``sigma`` (1.4826 MAD) over ``baseline_s`` ending ``guard_s`` before ``t_c``.
    (4) Refinement backwards to the start of the drop inside ``[t_c - guard_s, t_c]``,
    as the mean of two estimators with independent failure modes:
    (a) one-sided CUSUM ``S_j = max(0, S_(j-1) + b - ax_j - k_sigma*sigma)``: the drop
    starts after the last sample where ``S = 0`` (estimate: half a sample later); it
    reacts to the motor-cut coast-down step (~0.2-0.3 m/s^2, several sigma) present at
    t_b even when the brake bites later, but a cluster of noise can start it 1-4 samples
    early;  (b) least-squares hinge ``ax = b`` then ``b - s (t - tau)`` fitted on the
    samples up to 30 % of the drop, ``tau`` on a 0.5 ms grid; it averages the noise but
    is biased by the ramp shape (+/- 4 ms).
``"wheel"``
    Same algorithm on ``d(omega_mean)/dt`` [rad/s^2] of the wheel speeds after a
    zero-phase low-pass at ``wheel_cutoff_hz``; used only when ``ax_deck_mps2`` is absent.
    The symmetric filter smears the drop earlier (about -15 ms at 10 Hz, -3 ms at
    20 Hz); with the default tachometer model (0.05 rad/s steps, 0.02 rad/s noise) the
    measured error is -3 +/- 3 ms, worst case ~12 ms.
``"auto"``
    ``"brake"`` when a brake column with a rising edge exists, else ``"ax"``, else
    ``"wheel"``.

Accuracy (tests/test_runs_processing.py; 200 Hz, ax noise sd 0.05 m/s^2, cruise
6.94 m/s, motor-cut step 0.15-0.35 m/s^2, raised-cosine brake ramp 20-50 ms to 1.5, 3 or
5 m/s^2, random transient spike, onset off the sample grid, 40 seeds per level):
``"ax"`` error -0.5 +/- 2.1 ms (light), +1.3 +/- 1.7 ms (medium), +2.3 +/- 2.2 ms
(heavy), worst case 8 ms.  Without the motor-cut step the estimate is late by
+6 +/- 2.5 ms (worst 12 ms), the time a raised-cosine ramp needs to leave the noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import signal

from .format import BODY_SIGNALS, COMMAND_SIGNALS, SIGNALS, TIME

__all__ = [
    "align_body_to_vehicle",
    "butter_lowpass",
    "detect_braking_onset",
    "lowpass",
    "sampling_rate",
    "trim_stop",
]


def sampling_rate(df: pd.DataFrame) -> float:
    """Sampling rate of a run from its median time step.

    Parameters
    ----------
    df : pandas.DataFrame
        With ``time_s`` [s], at least 2 rows.

    Returns
    -------
    float
        ``1 / median(diff(time_s))`` [Hz].
    """
    t = df[TIME].to_numpy(dtype=np.float64)
    if len(t) < 2:
        raise ValueError("need at least 2 samples to get a sampling rate")
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise ValueError("time_s must be increasing")
    return 1.0 / dt


def butter_lowpass(
    values: np.ndarray,
    fs_hz: float,
    cutoff_hz: float,
    order: int,
    *,
    cutoff_name: str = "cutoff_hz",
    signal_name: str = "signal",
) -> np.ndarray:
    """Zero-phase Butterworth low-pass (``scipy.signal.sosfiltfilt``): the package's one filter.

    The filter of order ``order`` (second-order sections) is run forwards and backwards along
    the first axis, so the phase is zero and the magnitude response is squared:
    ``|H(f)|^2 = 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^(2N))`` (bilinear design), i.e. an
    amplitude gain of exactly 1/2 (-6 dB) at the cutoff. :func:`lowpass` applies it to the
    columns of a run (order 4, the paper's), the braking metrics to the deck deceleration
    (order 2).

    Parameters
    ----------
    values : array_like
        Uniformly sampled signal, shape ``(n,)``, or ``(n, k)`` for ``k`` signals.
    fs_hz : float
        Sampling rate [Hz].
    cutoff_hz : float
        Cutoff frequency of the single-pass filter [Hz], in ``(0, fs_hz / 2)``.
    order : int
        Order of the single-pass filter (the effective order is doubled by the two passes).
    cutoff_name, signal_name : str
        The caller's names of the cutoff and of the signal, for the error messages.

    Returns
    -------
    numpy.ndarray
        The filtered samples, float64, same shape as ``values``.

    Raises
    ------
    ValueError
        Cutoff not below the Nyquist frequency ``fs_hz / 2`` (or not positive), or too few
        samples for the filter padding.
    """
    nyquist = 0.5 * fs_hz
    if not 0 < cutoff_hz < nyquist:
        raise ValueError(
            f"{cutoff_name}={cutoff_hz} must be in (0, {nyquist:g}) Hz (positive and below the "
            "Nyquist frequency)"
        )
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:  # e.g. no column to filter
        return x.copy()
    sos = signal.butter(order, cutoff_hz, btype="low", fs=fs_hz, output="sos")
    try:
        return signal.sosfiltfilt(sos, x, axis=0)
    except ValueError as exc:
        raise ValueError(f"cannot filter {signal_name} ({x.shape[0]} samples): {exc}") from None


def lowpass(
    df: pd.DataFrame,
    columns: Sequence[str] | None = None,
    cutoff_hz: float = 20.0,
    order: int = 4,
) -> pd.DataFrame:
    """Zero-phase Butterworth low-pass filter of DataFrame columns, as in the paper.

    :func:`butter_lowpass` on each selected column: the filter of order ``order`` is run
    forwards and backwards, so the phase is zero and the amplitude gain is 1/2 at the cutoff.

    Parameters
    ----------
    df : pandas.DataFrame
        Uniformly sampled run with ``time_s`` [s].
    columns : sequence of str, optional
        Columns to filter; default every known sensor signal present (commands excluded).
    cutoff_hz : float
        Cutoff frequency of the single-pass Butterworth filter [Hz], below Nyquist.
    order : int
        Order of the single-pass filter (the effective order is doubled by filtfilt).

    Returns
    -------
    pandas.DataFrame
        A copy of ``df`` with the selected columns filtered.

    Raises
    ------
    ValueError
        Unknown column, cutoff not in (0, fs/2), or too few samples for the filter padding.
    """
    fs = sampling_rate(df)
    if columns is None:
        columns = [c for c in SIGNALS if c in df.columns and c not in COMMAND_SIGNALS]
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"columns not in the DataFrame: {missing}")
    columns = list(columns)
    filtered = butter_lowpass(
        df[columns].to_numpy(dtype=np.float64), fs, cutoff_hz, order, signal_name=f"{columns}"
    )
    out = df.copy()
    for j, col in enumerate(columns):
        out[col] = filtered[:, j]
    return out


# ----------------------------------------------------------------------------------------
# Braking onset
# ----------------------------------------------------------------------------------------


def _odd(n: float) -> int:
    k = max(1, int(round(n)))
    return k if k % 2 else k + 1


def _rolling_median(x: np.ndarray, window: int) -> np.ndarray:
    return pd.Series(x).rolling(window, center=True, min_periods=1).median().to_numpy()


def _brake_edge(t: np.ndarray, brake: np.ndarray, threshold: float) -> float | None:
    """First upward crossing of ``threshold`` by the brake command, linearly interpolated."""
    above = brake > threshold
    if not above.any():
        return None
    i = int(np.argmax(above))
    if i == 0:
        raise ValueError("brake command already above threshold at the first sample")
    b0, b1 = brake[i - 1], brake[i]
    return float(t[i - 1] + (threshold - b0) / (b1 - b0) * (t[i] - t[i - 1]))


@dataclass(frozen=True)
class _DropWindow:
    """Cruise baseline, noise and the window that contains the start of the drop."""

    t: np.ndarray
    x: np.ndarray
    b: float  # refined cruise baseline [signal unit]
    sigma: float  # noise sd of the cruise [signal unit]
    depth: float  # baseline - braking plateau [signal unit]
    i_s: int  # first sample of the search window (guard_s before the coarse crossing)
    i_c: int  # coarse crossing (50 % of the drop)


def _drop_window(
    t: np.ndarray, x: np.ndarray, baseline_s: float, guard_s: float, min_drop_sigma: float
) -> _DropWindow:
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    xm = _rolling_median(x, _odd(0.05 * fs))
    plateau = float(np.min(_rolling_median(x, _odd(0.2 * fs))))
    head = t <= t[0] + baseline_s
    b0 = float(np.median(x[head]))
    sigma0 = 1.4826 * float(np.median(np.abs(x[head] - b0)))
    depth = b0 - plateau
    if not depth > max(min_drop_sigma * sigma0, 1e-12):
        raise ValueError(
            f"no braking found: drop of {depth:.3g} below the baseline {b0:.3g} is not above "
            f"{min_drop_sigma:g} noise sd ({sigma0:.3g})"
        )
    i_c = int(np.argmax(xm < b0 - 0.5 * depth))
    t_c = t[i_c]
    base = (t >= t_c - guard_s - baseline_s) & (t < t_c - guard_s)
    if base.sum() < 5:
        raise ValueError(
            f"braking at {t_c:.3f} s starts too early: need {baseline_s + guard_s:.2f} s of "
            "cruise before it"
        )
    b = float(np.median(x[base]))
    sigma = max(1.4826 * float(np.median(np.abs(x[base] - b))), 1e-6 * depth)
    i_s = int(np.argmax(t >= t_c - guard_s))
    return _DropWindow(t, x, b, sigma, b - plateau, i_s, i_c)


def _cusum_onset(w: _DropWindow, k_sigma: float) -> float:
    """Half a sample after the last zero of the one-sided CUSUM before the coarse crossing."""
    kappa = k_sigma * w.sigma
    s = 0.0
    i_zero = w.i_s
    for j in range(w.i_s, w.i_c + 1):
        s = max(0.0, s + (w.b - w.x[j]) - kappa)
        if s == 0.0:
            i_zero = j
    dt = w.t[i_zero + 1] - w.t[i_zero]
    return float(w.t[i_zero] + 0.5 * dt)


def _hinge_onset(w: _DropWindow, level: float = 0.3, oversample: int = 10) -> float:
    """Least-squares hinge ``x = b`` then ``b - s (t - tau)``, fitted up to ``level`` of the drop.

    ``tau`` is searched on a grid ``oversample`` times finer than the sampling.
    """
    below = np.flatnonzero(w.x[w.i_s : w.i_c + 3] < w.b - level * w.depth)
    i_e = w.i_s + int(below[0]) if len(below) else w.i_c
    i_e = max(i_e, w.i_s + 2)
    tt = w.t[w.i_s : i_e + 1]
    y = w.b - w.x[w.i_s : i_e + 1]
    dt = float(tt[1] - tt[0])
    taus = np.arange(tt[0], tt[-1], dt / oversample)
    h = np.maximum(tt[None, :] - taus[:, None], 0.0)
    num = h @ y
    den = np.maximum((h * h).sum(axis=1), 1e-300)
    sse = float(y @ y) - np.where(num > 0, num * num / den, 0.0)
    return float(taus[int(np.argmin(sse))])


def _onset_from_drop(
    t: np.ndarray,
    x: np.ndarray,
    *,
    baseline_s: float,
    guard_s: float,
    k_sigma: float,
    min_drop_sigma: float,
) -> float:
    """Mean of the CUSUM and hinge onset estimates of the first sustained drop of ``x``."""
    w = _drop_window(t, x, baseline_s, guard_s, min_drop_sigma)
    return 0.5 * (_cusum_onset(w, k_sigma) + _hinge_onset(w))


def detect_braking_onset(
    df: pd.DataFrame,
    *,
    method: str = "auto",
    brake_threshold: float = 0.05,
    baseline_s: float = 0.5,
    guard_s: float = 0.15,
    k_sigma: float = 2.0,
    min_drop_sigma: float = 10.0,
    wheel_cutoff_hz: float = 20.0,
) -> float:
    """Braking onset time t_b of a run [s], by the methods of the module docstring
    ("Braking onset").

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s`` [s], uniformly sampled, starting in steady cruise at least
        ``baseline_s + guard_s`` before braking.
    method : {"auto", "brake", "ax", "wheel"}
        Signal used (see above).
    brake_threshold : float
        Level of the brake command defining its rising edge [dimensionless, 0..1].
    baseline_s : float
        Length of the cruise windows used for the baseline and noise estimates [s].
    guard_s : float
        Gap between the end of the refined baseline window and the coarse crossing [s];
        must exceed the brake rise time plus delay.
    k_sigma : float
        CUSUM reference value in noise standard deviations [dimensionless].
    min_drop_sigma : float
        Smallest braking depth accepted, in noise sd of the initial baseline [dimensionless].
    wheel_cutoff_hz : float
        Low-pass cutoff applied before differentiating the wheel speeds [Hz].

    Returns
    -------
    float
        Onset time on the ``time_s`` base [s].

    Raises
    ------
    ValueError
        Missing signals for the method, no braking found, braking too early in the record.
    """
    if method not in ("auto", "brake", "ax", "wheel"):
        raise ValueError(f"unknown method {method!r}")
    t = df[TIME].to_numpy(dtype=np.float64)
    if method in ("auto", "brake") and "brake" in df.columns:
        tb = _brake_edge(t, df["brake"].to_numpy(dtype=np.float64), brake_threshold)
        if tb is not None:
            return tb
        if method == "brake":
            raise ValueError(f"brake command never exceeds {brake_threshold}")
    elif method == "brake":
        raise ValueError("no 'brake' column")
    kwargs = dict(
        baseline_s=baseline_s, guard_s=guard_s, k_sigma=k_sigma, min_drop_sigma=min_drop_sigma
    )
    df = _crop_to_cruise_and_braking(df)
    t = df[TIME].to_numpy(dtype=np.float64)
    if method in ("auto", "ax") and "ax_deck_mps2" in df.columns:
        return _onset_from_drop(t, df["ax_deck_mps2"].to_numpy(dtype=np.float64), **kwargs)
    if method == "ax":
        raise ValueError("no 'ax_deck_mps2' column")
    wheels = [c for c in ("omega_front_radps", "omega_rear_radps") if c in df.columns]
    if not wheels:
        raise ValueError("no brake, ax_deck_mps2 or wheel-speed column to detect the onset")
    smooth = lowpass(df[[TIME, *wheels]], wheels, cutoff_hz=wheel_cutoff_hz)
    omega = smooth[wheels].to_numpy().mean(axis=1)
    return _onset_from_drop(t, np.gradient(omega, t), **kwargs)


def _crop_to_cruise_and_braking(
    df: pd.DataFrame, *, before_s: float = 3.0, after_s: float = 2.0, fraction: float = 0.02
) -> pd.DataFrame:
    """The part of a whole-maneuver record around the end of the top-speed cruise.

    A record of the paper's maneuver starts at standstill (start-up transients, then the
    acceleration), which the onset detector must not take for its cruise baseline. The
    braking onset lies just before the last sample at which the low-passed wheel speed is
    within ``fraction`` of its maximum (at the lightest braking, 0.84 m/s^2, that is about
    0.2 s after t_b). The record is cut to [that time - before_s, that time + after_s]; records
    without wheel speeds, or already shorter than that, are returned unchanged.
    """
    wheels = [c for c in ("omega_front_radps", "omega_rear_radps") if c in df.columns]
    t = df[TIME].to_numpy(dtype=np.float64)
    if not wheels or t[-1] - t[0] <= before_s + after_s:
        return df
    smooth = lowpass(df[[TIME, *wheels]], wheels, cutoff_hz=5.0)[wheels].to_numpy().max(axis=1)
    top = float(np.max(smooth))
    if not top > 0.0:
        return df
    last = int(np.flatnonzero(smooth >= (1.0 - fraction) * top)[-1])
    t_last = t[last]
    keep = (t >= t_last - before_s) & (t <= t_last + after_s)
    return df.loc[keep].reset_index(drop=True)


# ----------------------------------------------------------------------------------------
# Trimming and alignment
# ----------------------------------------------------------------------------------------


def trim_stop(
    df: pd.DataFrame,
    t_b: float,
    *,
    speed_threshold_mps: float = 0.2,
    omega_threshold_radps: float = 2.0,
    hold_s: float = 0.05,
    margin_s: float = 0.2,
) -> pd.DataFrame:
    """Cut the end of a stop, where the rider readjusts.

    The standstill time ``t_stop`` is the first time after ``t_b`` from which the speed stays
    below threshold for ``hold_s``: ``speed_mps < speed_threshold_mps`` when ``speed_mps`` is
    present, otherwise ``max(|omega_front|, |omega_rear|) < omega_threshold_radps`` (2 rad/s
    is 0.2 m/s for a 0.1 m wheel; above the tachometer noise, and the last 0.2 m/s take only
    ~0.04-0.13 s at 1.5-5 m/s^2).  Rows with ``time_s > t_stop + margin_s`` are dropped; the
    margin keeps the final pitch rebound of the stop, before the rider moves (>~0.5 s).
    A run that never reaches standstill is returned unchanged (as a copy).

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s`` [s].
    t_b : float
        Braking onset [s].
    speed_threshold_mps : float
        Standstill threshold on ``speed_mps`` [m/s].
    omega_threshold_radps : float
        Standstill threshold on the wheel speeds [rad/s].
    hold_s : float
        Time the speed must stay below threshold [s].
    margin_s : float
        Data kept after ``t_stop`` [s].

    Returns
    -------
    pandas.DataFrame
        The trimmed copy, RangeIndex.

    Raises
    ------
    ValueError
        Neither ``speed_mps`` nor a wheel speed is present.
    """
    t = df[TIME].to_numpy(dtype=np.float64)
    if "speed_mps" in df.columns:
        s = np.abs(df["speed_mps"].to_numpy(dtype=np.float64))
        thr = speed_threshold_mps
    else:
        wheels = [c for c in ("omega_front_radps", "omega_rear_radps") if c in df.columns]
        if not wheels:
            raise ValueError("trim_stop needs speed_mps or a wheel-speed column")
        s = np.abs(df[wheels].to_numpy(dtype=np.float64)).max(axis=1)
        thr = omega_threshold_radps
    n_hold = max(1, int(round(hold_s * sampling_rate(df))))
    # Forward-looking maximum over n_hold samples: below threshold for the whole hold time.
    fwd_max = pd.Series(s[::-1]).rolling(n_hold, min_periods=1).max().to_numpy()[::-1]
    candidates = np.flatnonzero((t > t_b) & (fwd_max < thr))
    if len(candidates) == 0:
        return df.copy()
    t_stop = t[candidates[0]]
    return df.loc[t <= t_stop + margin_s].reset_index(drop=True)


def align_body_to_vehicle(df: pd.DataFrame, trigger_offset_s: float) -> pd.DataFrame:
    """Shift the body (``gyro_*``) channels onto the vehicle clock and time base.

    With ``t_body = t_vehicle + trigger_offset_s`` (run-format convention), the body sample
    logged at stamp ``time_s = t`` happened at vehicle time ``t - trigger_offset_s``; the
    aligned value at vehicle time ``t`` is therefore the logged body signal at ``t +
    trigger_offset_s``, linearly interpolated.  Rows where ``t + trigger_offset_s`` falls
    outside the record are dropped, so the result is NaN-free.  Set the run's
    ``trigger_offset_s`` to 0 after alignment.

    Parameters
    ----------
    df : pandas.DataFrame
        Run with ``time_s`` [s] (vehicle time base).
    trigger_offset_s : float
        Body clock offset [s].

    Returns
    -------
    pandas.DataFrame
        Copy with aligned body channels, RangeIndex.

    Raises
    ------
    ValueError
        The offset is longer than the record.
    """
    t = df[TIME].to_numpy(dtype=np.float64)
    body = [c for c in BODY_SIGNALS if c in df.columns]
    if not body or trigger_offset_s == 0:
        return df.reset_index(drop=True)
    at = t + trigger_offset_s
    tol = 1e-9 * float(np.median(np.diff(t)))
    keep = (at >= t[0] - tol) & (at <= t[-1] + tol)
    if not keep.any():
        raise ValueError(f"trigger_offset_s={trigger_offset_s} s is longer than the record")
    out = df.loc[keep].reset_index(drop=True)
    for col in body:
        out[col] = np.interp(at[keep], t, df[col].to_numpy(dtype=np.float64))
    return out
