"""Peak-based error measure of the paper (Eq. 4-9) and time-domain agreement measures.

The tuning cost of Vella, Digo and Vigliani (Multibody Syst Dyn 66 (2026) 783-808, section 3.2)
compares a numerical signal ``s_n`` with the experimental one ``s_e`` only through three features
extracted in the window ``t in [t_b, t_b + T0]`` (``T0 = 0.5 s``) that starts at each run's own
braking instant ``t_b``:

* ``u = max(s)`` (Eq. 6), ``v = min(s)`` (Eq. 7), ``m = max(|s|)`` (Eq. 8),
* ``tau = t(s = u) - t(s = v)`` (Eq. 9), the signed time gap from the minimum to the maximum.

The per-signal error (Eq. 5) is::

    eps_k = min(|u_n - u_e| / m_e, 1) + min(|v_n - v_e| / m_e, 1)
            + min(|tau_n - tau_e| / |tau_e|, 1)

where ``m_e`` is the experimental ``m``; the cost is the sum over signals (Eq. 4). Each term is
saturated at 1 (the paper: "saturated to 1 to ensure the same weight to three different error
contributions"), so ``eps_k`` lies in ``[0, 3]``.

Degenerate denominators (not covered by the paper) are defined here as the limit of the
saturated ratio: when ``m_e == 0`` (or ``tau_e == 0``) the term is ``0`` if the numerator is
exactly ``0`` as well, and ``1`` (saturated) otherwise.

The module also gives the time-domain agreement measures of the paper's Table 2 (Pearson's ``R``
over the first 1 s of braking) and an RMS error, with the simulated signal linearly interpolated
onto the measured time base, time being taken relative to each run's own ``t_b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from scooter_drake.schema import TIME

__all__ = [
    "DEFAULT_SIGNALS",
    "DEFAULT_WINDOW_S",
    "DEFAULT_CORRELATION_WINDOW_S",
    "TIME_COLUMN",
    "PeakFeatures",
    "SignalError",
    "CostBreakdown",
    "peak_features",
    "saturated_ratio",
    "signal_error",
    "cost",
    "pearson_r",
    "rms_error",
    "agreement_table",
]

#: Signals of the paper's cost (section 3.2): deck a_x, trunk omega_y, thigh omega_z, shank omega_z.
DEFAULT_SIGNALS: tuple[str, ...] = (
    "ax_deck_mps2",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)
#: ``T0`` of Eq. 6-8 [s].
DEFAULT_WINDOW_S: float = 0.5
#: Window of the paper's Table 2 correlation coefficients: first 1 s of braking [s].
DEFAULT_CORRELATION_WINDOW_S: float = 1.0
#: Name of the time column of the shared DataFrame contract [s], :data:`scooter_drake.schema.TIME`.
TIME_COLUMN: str = TIME

# Absolute tolerance [s] used when selecting samples in a window, so that a window end computed
# as ``t_b + T0`` in floating point does not drop a sample lying on the boundary.
_WINDOW_TOL_S: float = 1e-9


@dataclass(frozen=True)
class PeakFeatures:
    """Peak features of one signal in one window (Eq. 6-9).

    Attributes
    ----------
    u : float
        Maximum of the signal in the window (Eq. 6), in the signal's unit.
    v : float
        Minimum of the signal in the window (Eq. 7), in the signal's unit.
    m : float
        Maximum absolute value in the window (Eq. 8), ``max(|u|, |v|)``.
    t_u : float
        Time of the maximum [s], in the time base of the input (first occurrence on ties).
    t_v : float
        Time of the minimum [s], in the time base of the input (first occurrence on ties).
    n_samples : int
        Number of samples in the window.
    """

    u: float
    v: float
    m: float
    t_u: float
    t_v: float
    n_samples: int

    @property
    def tau(self) -> float:
        """Signed time gap ``t(s = u) - t(s = v)`` [s] (Eq. 9).

        Positive when the maximum comes after the minimum.
        """
        return self.t_u - self.t_v


@dataclass(frozen=True)
class SignalError:
    """Error terms of Eq. 5 for one signal.

    Attributes
    ----------
    eps_u : float
        ``min(|u_n - u_e| / m_e, 1)``, dimensionless.
    eps_v : float
        ``min(|v_n - v_e| / m_e, 1)``, dimensionless.
    eps_tau : float
        ``min(|tau_n - tau_e| / |tau_e|, 1)``, dimensionless.
    numerical : PeakFeatures or None
        Features of the numerical (simulated) signal.
    experimental : PeakFeatures or None
        Features of the experimental (measured) signal.
    """

    eps_u: float
    eps_v: float
    eps_tau: float
    numerical: PeakFeatures | None = None
    experimental: PeakFeatures | None = None

    @property
    def total(self) -> float:
        """``eps_k = eps_u + eps_v + eps_tau`` (Eq. 5), in ``[0, 3]``."""
        return self.eps_u + self.eps_v + self.eps_tau


@dataclass(frozen=True)
class CostBreakdown:
    """Cost of Eq. 4 with its per-signal breakdown.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per signal (index ``signal``) with columns ``eps_u``, ``eps_v``, ``eps_tau``,
        ``eps`` (Eq. 5) and the features behind them: ``u_n``, ``u_e``, ``v_n``, ``v_e``,
        ``m_e``, ``tau_n``, ``tau_e`` (signal units and seconds).
    window_s : float
        ``T0`` used [s].
    """

    table: pd.DataFrame
    window_s: float

    @property
    def total(self) -> float:
        """``C = sum_k eps_k`` (Eq. 4), in ``[0, 3 N]``."""
        return float(self.table["eps"].sum())


def _as_1d(name: str, values: object) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    return arr


def _check_time_base(time_name: str, time: np.ndarray, sig_name: str, sig: np.ndarray) -> None:
    if time.shape != sig.shape:
        raise ValueError(
            f"{time_name} and {sig_name} must have the same length, got {time.size} and {sig.size}"
        )
    if np.isnan(time).any():
        raise ValueError(f"{time_name} contains NaN")
    if time.size > 1 and np.any(np.diff(time) < 0.0):
        raise ValueError(f"{time_name} must be non-decreasing")


def _window_mask(time: np.ndarray, t_start: float, t_end: float) -> np.ndarray:
    return (time >= t_start - _WINDOW_TOL_S) & (time <= t_end + _WINDOW_TOL_S)


def _check_window(window_s: float) -> None:
    if not np.isfinite(window_s) or window_s <= 0.0:
        raise ValueError(f"window_s must be positive, got {window_s}")


def peak_features(
    time_s: Sequence[float] | np.ndarray,
    signal: Sequence[float] | np.ndarray,
    t_start: float,
    t_end: float,
    *,
    name: str = "signal",
) -> PeakFeatures:
    """Extract ``u``, ``v``, ``m`` and the times of the extremes in ``[t_start, t_end]`` (Eq. 6-9).

    The extremes are taken over the raw samples in the closed window (no interpolation between
    samples); on ties the first occurrence is used.

    Parameters
    ----------
    time_s : array_like
        Sample times [s], non-decreasing.
    signal : array_like
        Signal samples, same length as ``time_s``.
    t_start, t_end : float
        Window bounds [s], ``t_start < t_end``; for Eq. 6-8, ``t_b`` and ``t_b + T0``.
    name : str, optional
        Signal name used in error messages.

    Returns
    -------
    PeakFeatures

    Raises
    ------
    ValueError
        If the window is empty or reversed, has fewer than 2 samples (a time gap needs two), or
        contains NaN samples, or if the time base is invalid.
    """
    t = _as_1d("time_s", time_s)
    s = _as_1d(name, signal)
    _check_time_base("time_s", t, name, s)
    if not (np.isfinite(t_start) and np.isfinite(t_end)) or t_end <= t_start:
        raise ValueError(
            f"window of {name!r} must satisfy t_start < t_end, got [{t_start}, {t_end}] s"
        )
    mask = _window_mask(t, t_start, t_end)
    n = int(mask.sum())
    if n < 2:
        span = f"[{t[0]}, {t[-1]}] s" if t.size else "empty"
        raise ValueError(
            f"window [{t_start}, {t_end}] s of {name!r} holds {n} sample(s), need at least 2 "
            f"(data span {span})"
        )
    tw = t[mask]
    sw = s[mask]
    n_nan = int(np.isnan(sw).sum())
    if n_nan:
        raise ValueError(f"{name!r} has {n_nan} NaN sample(s) in window [{t_start}, {t_end}] s")
    i_u, i_v = int(np.argmax(sw)), int(np.argmin(sw))
    u, v = float(sw[i_u]), float(sw[i_v])
    return PeakFeatures(
        u=u, v=v, m=max(abs(u), abs(v)), t_u=float(tw[i_u]), t_v=float(tw[i_v]), n_samples=n
    )


def saturated_ratio(numerator: float, denominator: float) -> float:
    """``min(|numerator| / |denominator|, 1)``, the saturated error term of Eq. 5.

    A zero denominator gives ``0`` if the numerator is exactly zero too, else ``1``.

    Parameters
    ----------
    numerator, denominator : float
        Finite values.

    Returns
    -------
    float
        Value in ``[0, 1]``.

    Raises
    ------
    ValueError
        If either argument is not finite.
    """
    if not (np.isfinite(numerator) and np.isfinite(denominator)):
        raise ValueError(
            f"saturated_ratio needs finite values, got numerator={numerator}, "
            f"denominator={denominator}"
        )
    num = abs(float(numerator))
    den = abs(float(denominator))
    if den == 0.0:
        return 0.0 if num == 0.0 else 1.0
    return min(num / den, 1.0)


def _error_from_features(num: PeakFeatures, exp: PeakFeatures) -> SignalError:
    return SignalError(
        eps_u=saturated_ratio(num.u - exp.u, exp.m),
        eps_v=saturated_ratio(num.v - exp.v, exp.m),
        eps_tau=saturated_ratio(num.tau - exp.tau, exp.tau),
        numerical=num,
        experimental=exp,
    )


def signal_error(
    sim_time: Sequence[float] | np.ndarray,
    sim_signal: Sequence[float] | np.ndarray,
    meas_time: Sequence[float] | np.ndarray,
    meas_signal: Sequence[float] | np.ndarray,
    t_b_sim: float,
    t_b_meas: float,
    window_s: float = DEFAULT_WINDOW_S,
    *,
    name: str = "signal",
) -> SignalError:
    """Error ``eps_k`` of Eq. 5 between a numerical and an experimental signal.

    The features are taken over ``[t_b_sim, t_b_sim + window_s]`` on the simulated run and
    ``[t_b_meas, t_b_meas + window_s]`` on the measured run, each on its own samples; ``tau`` is
    a time difference, so the two time bases need not be aligned.

    Parameters
    ----------
    sim_time, sim_signal : array_like
        Numerical run: times [s] and samples.
    meas_time, meas_signal : array_like
        Experimental run: times [s] and samples (same unit as ``sim_signal``).
    t_b_sim, t_b_meas : float
        Braking instants of the two runs [s].
    window_s : float, optional
        ``T0`` [s], default 0.5 s (section 3.2).
    name : str, optional
        Signal name used in error messages.

    Returns
    -------
    SignalError
        ``eps_u``, ``eps_v``, ``eps_tau`` (each saturated at 1) and ``total``.

    Raises
    ------
    ValueError
        See :func:`peak_features`; also if ``window_s <= 0``.
    """
    _check_window(window_s)
    num = peak_features(
        sim_time, sim_signal, t_b_sim, t_b_sim + window_s, name=f"{name} (simulated)"
    )
    exp = peak_features(
        meas_time, meas_signal, t_b_meas, t_b_meas + window_s, name=f"{name} (measured)"
    )
    return _error_from_features(num, exp)


def _column(df: pd.DataFrame, column: str, which: str) -> np.ndarray:
    if column not in df.columns:
        raise ValueError(f"{which} DataFrame has no column {column!r}")
    return df[column].to_numpy(dtype=float)


def cost(
    sim_df: pd.DataFrame,
    meas_df: pd.DataFrame,
    t_b_sim: float,
    t_b_meas: float,
    signals: Sequence[str] = DEFAULT_SIGNALS,
    window_s: float = DEFAULT_WINDOW_S,
) -> CostBreakdown:
    """Cost ``C = sum_k eps_k`` of Eq. 4 between a simulated and a measured run.

    Parameters
    ----------
    sim_df, meas_df : pandas.DataFrame
        Runs in the shared column contract; both need ``time_s`` [s] and every column of
        ``signals``.
    t_b_sim, t_b_meas : float
        Braking instants of the two runs [s].
    signals : sequence of str, optional
        Columns compared; default :data:`DEFAULT_SIGNALS` (the paper's four signals).
    window_s : float, optional
        ``T0`` [s], default 0.5 s.

    Returns
    -------
    CostBreakdown
        ``.table`` with one row per signal and ``.total``.

    Raises
    ------
    ValueError
        If a column is missing (the message names it and the frame), ``signals`` is empty or
        has duplicates, or a window is invalid (see :func:`peak_features`).
    """
    signals = tuple(signals)
    if not signals:
        raise ValueError("signals must name at least one column")
    if len(set(signals)) != len(signals):
        raise ValueError(f"signals has duplicates: {signals}")
    t_sim = _column(sim_df, TIME_COLUMN, "simulated")
    t_meas = _column(meas_df, TIME_COLUMN, "measured")
    rows = []
    for sig in signals:
        err = signal_error(
            t_sim,
            _column(sim_df, sig, "simulated"),
            t_meas,
            _column(meas_df, sig, "measured"),
            t_b_sim,
            t_b_meas,
            window_s,
            name=sig,
        )
        num, exp = err.numerical, err.experimental
        assert num is not None and exp is not None
        rows.append(
            {
                "signal": sig,
                "eps_u": err.eps_u,
                "eps_v": err.eps_v,
                "eps_tau": err.eps_tau,
                "eps": err.total,
                "u_n": num.u,
                "u_e": exp.u,
                "v_n": num.v,
                "v_e": exp.v,
                "m_e": exp.m,
                "tau_n": num.tau,
                "tau_e": exp.tau,
            }
        )
    table = pd.DataFrame(rows).set_index("signal")
    return CostBreakdown(table=table, window_s=float(window_s))


def _aligned(
    sim_time: Sequence[float] | np.ndarray,
    sim_signal: Sequence[float] | np.ndarray,
    meas_time: Sequence[float] | np.ndarray,
    meas_signal: Sequence[float] | np.ndarray,
    t_b_sim: float,
    t_b_meas: float,
    window_s: float,
    name: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Measured samples in ``[0, window_s]`` after ``t_b_meas`` and the simulation on them."""
    _check_window(window_s)
    ts = _as_1d("sim_time", sim_time)
    ss = _as_1d(f"{name} (simulated)", sim_signal)
    tm = _as_1d("meas_time", meas_time)
    sm = _as_1d(f"{name} (measured)", meas_signal)
    _check_time_base("sim_time", ts, f"{name} (simulated)", ss)
    _check_time_base("meas_time", tm, f"{name} (measured)", sm)
    rel_m = tm - t_b_meas
    mask = _window_mask(rel_m, 0.0, window_s)
    n = int(mask.sum())
    if n < 3:
        raise ValueError(
            f"measured {name!r} has {n} sample(s) in the first {window_s} s after "
            f"t_b = {t_b_meas} s, need at least 3"
        )
    rel_w = rel_m[mask]
    meas_w = sm[mask]
    if ts.size < 2:
        raise ValueError(f"simulated {name!r} needs at least 2 samples, got {ts.size}")
    rel_s = ts - t_b_sim
    lo, hi = rel_w[0], rel_w[-1]
    if lo < rel_s[0] - _WINDOW_TOL_S or hi > rel_s[-1] + _WINDOW_TOL_S:
        raise ValueError(
            f"simulated {name!r} covers [{rel_s[0]}, {rel_s[-1]}] s relative to t_b, which does "
            f"not contain the measured window [{lo}, {hi}] s (no extrapolation)"
        )
    if np.isnan(meas_w).any():
        raise ValueError(f"measured {name!r} has NaN samples in the comparison window")
    sim_on_meas = np.interp(rel_w, rel_s, ss)
    if np.isnan(sim_on_meas).any():
        raise ValueError(f"simulated {name!r} has NaN samples in the comparison window")
    return sim_on_meas, meas_w


def pearson_r(
    sim_time: Sequence[float] | np.ndarray,
    sim_signal: Sequence[float] | np.ndarray,
    meas_time: Sequence[float] | np.ndarray,
    meas_signal: Sequence[float] | np.ndarray,
    t_b_sim: float,
    t_b_meas: float,
    window_s: float = DEFAULT_CORRELATION_WINDOW_S,
    *,
    name: str = "signal",
) -> float:
    """Pearson correlation coefficient ``R`` over the first ``window_s`` of braking (Table 2).

    The simulated signal is linearly interpolated onto the measured samples with
    ``t - t_b_meas`` in ``[0, window_s]``, time being relative to each run's own ``t_b``.

    Parameters
    ----------
    sim_time, sim_signal, meas_time, meas_signal : array_like
        The two runs: times [s] and samples.
    t_b_sim, t_b_meas : float
        Braking instants [s].
    window_s : float, optional
        Window length [s], default 1.0 s as in the paper's Table 2.
    name : str, optional
        Signal name used in error messages.

    Returns
    -------
    float
        ``R`` in ``[-1, 1]``, dimensionless.

    Raises
    ------
    ValueError
        If fewer than 3 measured samples fall in the window, the simulation does not cover it,
        there are NaN samples, or either signal is constant in the window (``R`` undefined).
    """
    sim_w, meas_w = _aligned(
        sim_time, sim_signal, meas_time, meas_signal, t_b_sim, t_b_meas, window_s, name
    )
    ds = sim_w - sim_w.mean()
    dm = meas_w - meas_w.mean()
    ss = float(np.sqrt(np.sum(ds * ds)))
    sm = float(np.sqrt(np.sum(dm * dm)))
    if ss == 0.0 or sm == 0.0:
        which = "simulated" if ss == 0.0 else "measured"
        raise ValueError(f"{which} {name!r} is constant in the window: Pearson R is undefined")
    return float(np.clip(np.sum(ds * dm) / (ss * sm), -1.0, 1.0))


def rms_error(
    sim_time: Sequence[float] | np.ndarray,
    sim_signal: Sequence[float] | np.ndarray,
    meas_time: Sequence[float] | np.ndarray,
    meas_signal: Sequence[float] | np.ndarray,
    t_b_sim: float,
    t_b_meas: float,
    window_s: float = DEFAULT_CORRELATION_WINDOW_S,
    *,
    name: str = "signal",
) -> float:
    """Root-mean-square difference ``sqrt(mean((s_n - s_e)^2))`` over the first ``window_s``.

    Same alignment as :func:`pearson_r`; the mean is over the measured samples in the window.

    Returns
    -------
    float
        RMS error in the signal's unit.

    Raises
    ------
    ValueError
        As :func:`pearson_r`, except that constant signals are allowed.
    """
    sim_w, meas_w = _aligned(
        sim_time, sim_signal, meas_time, meas_signal, t_b_sim, t_b_meas, window_s, name
    )
    return float(np.sqrt(np.mean((sim_w - meas_w) ** 2)))


def agreement_table(
    sim_df: pd.DataFrame,
    meas_df: pd.DataFrame,
    t_b_sim: float,
    t_b_meas: float,
    signals: Sequence[str] = DEFAULT_SIGNALS,
    window_s: float = DEFAULT_CORRELATION_WINDOW_S,
) -> pd.DataFrame:
    """Pearson ``R`` and RMS error per signal (the paper's Table 2 plus RMS).

    Parameters
    ----------
    sim_df, meas_df : pandas.DataFrame
        Runs in the shared column contract (``time_s`` and the ``signals`` columns).
    t_b_sim, t_b_meas : float
        Braking instants [s].
    signals : sequence of str, optional
        Columns compared, default :data:`DEFAULT_SIGNALS`.
    window_s : float, optional
        Window [s], default 1.0 s.

    Returns
    -------
    pandas.DataFrame
        Index ``signal``; columns ``pearson_r`` (NaN where a signal is constant) and
        ``rms_error`` (signal units).

    Raises
    ------
    ValueError
        If a column is missing or the windows are invalid.
    """
    t_sim = _column(sim_df, TIME_COLUMN, "simulated")
    t_meas = _column(meas_df, TIME_COLUMN, "measured")
    rows = []
    for sig in signals:
        s_sim = _column(sim_df, sig, "simulated")
        s_meas = _column(meas_df, sig, "measured")
        args = (t_sim, s_sim, t_meas, s_meas, t_b_sim, t_b_meas, window_s)
        rms = rms_error(*args, name=sig)
        try:
            r = pearson_r(*args, name=sig)
        except ValueError as exc:
            if "constant" not in str(exc):
                raise
            r = float("nan")
        rows.append({"signal": sig, "pearson_r": r, "rms_error": rms})
    return pd.DataFrame(rows).set_index("signal")
