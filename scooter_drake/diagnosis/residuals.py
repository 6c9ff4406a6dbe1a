"""Residuals of a measured run against the model's simulation, and what structure they hold.

Pure numpy / scipy / pandas (no Drake). Three steps, each usable on its own:

1. :func:`residual_series` - measured minus simulated for each signal, the simulation linearly
   interpolated onto the measured time base after aligning both runs on their own braking
   onset ``t_b`` (time ``t - t_b``), over the whole overlap of the two records (not only the
   tuning window of :mod:`scooter_drake.evaluation.cost`). :func:`aligned_simulation` gives the
   model's states and inputs on the same rows, for the phase labels and the feature library.
2. :func:`phase_labels` - the maneuver phase of every sample (standstill, acceleration, cruise,
   braking onset, braking, lock, stop; thresholds in :class:`PhaseThresholds`).
3. :func:`residual_structure` - per signal: bias, drift, dominant frequencies, energy per
   phase, whiteness (Ljung-Box) and the RMS against the sensor's noise, correlation with a
   feature library (:func:`correlation_features`), and a verdict ``"white noise at the sensor
   level"`` or ``"structured: <reasons>"``.

:func:`residual_report` chains the three for a run (``.data``, ``.t_brake_s``) and its
simulation, with the rig's default sensor noise (:func:`sensor_noise`).

Body signals (``gyro_*``) of a measured run must be aligned to the vehicle clock first
(:func:`scooter_drake.runs.processing.align_body_to_vehicle`). The whiteness test expects the
*unfiltered* measured signals: a zero-phase low-pass (the paper's 20 Hz filter) colours the
sensor noise, and the Ljung-Box test then rightly calls the residual autocorrelated.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import signal as sps
from scipy import stats

__all__ = [
    "DEFAULT_BRAKE_DELAYS_S",
    "PHASES",
    "PhaseThresholds",
    "StructureReport",
    "aligned_simulation",
    "autocorrelation",
    "correlation_features",
    "effective_sample_size",
    "ljung_box",
    "phase_labels",
    "residual_report",
    "residual_series",
    "residual_structure",
    "sensor_noise",
]

TIME = "time_s"
T_REL = "t_rel_s"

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

#: Delays of the brake command in the correlation library [s] (10, 20, 50, 100 ms).
DEFAULT_BRAKE_DELAYS_S: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1)

# Columns of the simulation that are never features (time, positions, measured signals).
_NON_FEATURES = re.compile(r"^(time_s|t_rel_s|x_deck_m|z_deck_m|ax_deck_mps2|gyro_.*|omega_.*)$")
# Rider joint angles / rates when the simulation logs them (q_<joint>, qd_<joint>, v_<joint>,
# <joint>_rad, <joint>_radps other than deck pitch, gyros and wheel speeds).
_JOINT = re.compile(r"^(q_|qd_|v_).+|.+_rad$|.+_radps$")


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------
def _require_columns(frame: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    if not isinstance(frame, pd.DataFrame):
        raise ValueError(f"{what} must be a pandas DataFrame, got {type(frame).__name__}")
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what} lacks column(s) {missing}; it has {list(frame.columns)}")


def _finite_array(values, name: str) -> np.ndarray:
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be numeric: {err}") from err
    bad = ~np.isfinite(x)
    if bad.any():
        first = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(f"{name} has {int(bad.sum())} NaN/inf value(s) (first at row {first})")
    return x


def _time_base(values, name: str) -> np.ndarray:
    t = _finite_array(values, name)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"{name} must be a 1-D time base with >= 2 samples")
    if not np.all(np.diff(t) > 0):
        raise ValueError(f"{name} must be strictly increasing")
    return t


def _finite_scalar(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a number, got {value!r}") from err
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------
# 1. residual series
# --------------------------------------------------------------------------------------------
def _overlap_rows(t_meas_rel: np.ndarray, t_sim_rel: np.ndarray) -> np.ndarray:
    tol = 1e-9
    keep = (t_meas_rel >= t_sim_rel[0] - tol) & (t_meas_rel <= t_sim_rel[-1] + tol)
    if not keep.any():
        raise ValueError(
            "measured and simulated records do not overlap after aligning on t_b: measured "
            f"t - t_b in [{t_meas_rel[0]:.3f}, {t_meas_rel[-1]:.3f}] s, simulated in "
            f"[{t_sim_rel[0]:.3f}, {t_sim_rel[-1]:.3f}] s"
        )
    return keep


def aligned_simulation(
    measured: pd.DataFrame,
    simulated: pd.DataFrame,
    t_b_meas: float,
    t_b_sim: float,
    columns: Sequence[str] | None = None,
) -> pd.DataFrame:
    """The simulation on the measured time base, aligned on each run's braking onset.

    The simulated sample at ``t_sim = t_b_sim + (t_meas - t_b_meas)`` is linearly interpolated
    for every measured row inside the overlap of both records (the rows of
    :func:`residual_series`).

    Parameters
    ----------
    measured : pandas.DataFrame
        Measured run with ``time_s`` [s] (vehicle clock).
    simulated : pandas.DataFrame
        Simulation with ``time_s`` [s] and numeric columns.
    t_b_meas, t_b_sim : float
        Braking onset of the measured and of the simulated run, each on its own time base [s].
    columns : sequence of str, optional
        Simulated columns to carry over; default every numeric column except ``time_s``.

    Returns
    -------
    pandas.DataFrame
        ``time_s`` (measured time [s]), ``t_rel_s`` (``time_s - t_b_meas`` [s]) and the
        interpolated columns (simulation units). ``attrs["t_b_s"] = t_b_meas``.

    Raises
    ------
    ValueError
        Missing ``time_s`` or requested columns, non-increasing time, NaN, no overlap.
    """
    _require_columns(measured, [TIME], "measured")
    _require_columns(simulated, [TIME], "simulated")
    t_b_meas = _finite_scalar(t_b_meas, "t_b_meas")
    t_b_sim = _finite_scalar(t_b_sim, "t_b_sim")
    t_meas = _time_base(measured[TIME], "measured time_s")
    t_sim = _time_base(simulated[TIME], "simulated time_s")
    if columns is None:
        columns = [
            c
            for c in simulated.columns
            if c != TIME and pd.api.types.is_numeric_dtype(simulated[c])
        ]
    _require_columns(simulated, columns, "simulated")
    rel_meas = t_meas - t_b_meas
    rel_sim = t_sim - t_b_sim
    keep = _overlap_rows(rel_meas, rel_sim)
    out = {TIME: t_meas[keep], T_REL: rel_meas[keep]}
    for name in columns:
        x = _finite_array(simulated[name], f"simulated {name}")
        out[name] = np.interp(rel_meas[keep], rel_sim, x)
    frame = pd.DataFrame(out)
    frame.attrs["t_b_s"] = t_b_meas
    return frame


def residual_series(
    measured: pd.DataFrame,
    simulated: pd.DataFrame,
    signals: Sequence[str] | None,
    t_b_meas: float,
    t_b_sim: float,
) -> pd.DataFrame:
    """Measured minus simulated signals on the measured time base, aligned on ``t_b``.

    Time is taken relative to each run's own braking onset; the simulation is linearly
    interpolated at ``t_sim = t_b_sim + (t_meas - t_b_meas)`` for every measured sample inside
    the overlap of both records (the whole overlap, not only a tuning window).

    Parameters
    ----------
    measured : pandas.DataFrame
        Measured run: ``time_s`` [s] and the signals (SI units; body signals already aligned to
        the vehicle clock).
    simulated : pandas.DataFrame
        Simulation of the same maneuver: ``time_s`` [s] and the same signals.
    signals : sequence of str or None
        Signals to compare; ``None``: every column other than ``time_s`` present in both.
    t_b_meas, t_b_sim : float
        Braking onset of the measured and simulated run, each on its own time base [s].

    Returns
    -------
    pandas.DataFrame
        ``time_s`` (measured time [s]), ``t_rel_s`` (``time_s - t_b_meas`` [s]) and one column
        per signal: measured - simulated [signal unit]. ``attrs``: ``t_b_s`` (= ``t_b_meas``),
        ``t_b_sim_s``, ``signals``.

    Raises
    ------
    ValueError
        Missing columns, NaN/inf values, non-increasing time, no common signal, no overlap.
    """
    _require_columns(measured, [TIME], "measured")
    _require_columns(simulated, [TIME], "simulated")
    if signals is None:
        signals = [c for c in measured.columns if c != TIME and c in simulated.columns]
        if not signals:
            raise ValueError("measured and simulated have no signal column in common")
    signals = list(signals)
    if not signals:
        raise ValueError("signals is empty")
    _require_columns(measured, signals, "measured")
    _require_columns(simulated, signals, "simulated")
    sim = aligned_simulation(measured, simulated, t_b_meas, t_b_sim, columns=signals)
    t_meas = measured[TIME].to_numpy(dtype=np.float64)
    keep = np.isin(t_meas, sim[TIME].to_numpy())
    out = {TIME: sim[TIME].to_numpy(), T_REL: sim[T_REL].to_numpy()}
    for name in signals:
        m = _finite_array(measured[name], f"measured {name}")[keep]
        out[name] = m - sim[name].to_numpy()
    frame = pd.DataFrame(out)
    frame.attrs.update(t_b_s=float(t_b_meas), t_b_sim_s=float(t_b_sim), signals=signals)
    return frame


# --------------------------------------------------------------------------------------------
# 2. phase labels
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseThresholds:
    """Thresholds of :func:`phase_labels`.

    Parameters
    ----------
    standstill_speed_mps : float
        Before ``t_b``, a sample is *standstill* when ``|v| <`` this [m/s] and the throttle is
        off. Default 0.05 m/s (the stop threshold: a walking-pace creep is 1 m/s).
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
        After the onset, a wheel with ``|omega| <`` this [rad/s] is locked. Default 0.3 rad/s
        (0.03 m/s at r = 0.11 m).
    lock_speed_mps : float
        ... but only while ``|v| >`` this [m/s]; default 0.5 m/s (a wheel near standstill is
        not "locked").
    stop_speed_mps : float
        After ``t_b``, ``|v| <`` this is *stop* [m/s]. Default 0.05 m/s.
    """

    standstill_speed_mps: float = 0.05
    throttle_off: float = 0.01
    acceleration_mps2: float = 0.2
    smoothing_s: float = 0.2
    onset_s: float = 0.3
    lock_omega_radps: float = 0.3
    lock_speed_mps: float = 0.5
    stop_speed_mps: float = 0.05

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"PhaseThresholds.{name} must be finite and >= 0, got {val!r}")


def _smoothed_derivative(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    dt = float(np.median(np.diff(t)))
    n = len(x)
    w = int(round(window_s / dt)) | 1  # odd
    w = min(w, n if n % 2 else n - 1)
    if w >= 5:
        return sps.savgol_filter(x, w, 2, deriv=1, delta=dt, mode="interp")
    return np.gradient(x, t)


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
    _require_columns(frame, [TIME, "speed_mps"], "frame")
    t_b = _finite_scalar(t_b, "t_b")
    t = _time_base(frame[TIME], "time_s")
    v = _finite_array(frame["speed_mps"], "speed_mps")
    speed = np.abs(v)
    if "throttle" in frame.columns:
        throttle_on = _finite_array(frame["throttle"], "throttle") > th.throttle_off
    else:
        throttle_on = None
    dvdt = _smoothed_derivative(t, v, th.smoothing_s)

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
    omegas = [c for c in ("omega_front_radps", "omega_rear_radps") if c in frame.columns]
    if omegas:
        w_min = np.min(np.abs(np.column_stack([_finite_array(frame[c], c) for c in omegas])), 1)
        locked = (w_min < th.lock_omega_radps) & (speed > th.lock_speed_mps)
        labels[after & locked] = "lock"
    labels[after & (t < t_b + th.onset_s)] = "braking onset"
    labels[after & (speed < th.stop_speed_mps)] = "stop"
    return pd.Series(
        pd.Categorical(labels, categories=list(PHASES)), index=frame.index, name="phase"
    )


# --------------------------------------------------------------------------------------------
# feature library for the correlations
# --------------------------------------------------------------------------------------------
def _delayed(t: np.ndarray, x: np.ndarray, delay_s: float) -> np.ndarray:
    """``x(t - delay)``, held at ``x[0]`` before the record."""
    return np.interp(t - delay_s, t, x, left=x[0], right=x[-1])


def correlation_features(
    frame: pd.DataFrame,
    brake_delays_s: Sequence[float] = DEFAULT_BRAKE_DELAYS_S,
    joints: bool = True,
) -> pd.DataFrame:
    """Feature library for :func:`residual_structure` from the model's states and inputs.

    Built from whatever columns exist: ``speed`` [m/s], ``speed^2`` [(m/s)^2] (from
    ``speed_mps``); ``slip_front``, ``slip_rear`` [-]; ``fz_front``, ``fz_rear`` [N];
    ``fx_front``, ``fx_rear`` [N]; ``brake`` [-] and its delayed copies ``brake(t-10ms)`` ...
    (``brake(t - d)``, held at the first value before the record); ``pitch_deck`` [rad] and
    ``pitch_rate`` [rad/s] (Savitzky-Golay derivative); ``throttle`` [-]; rider joint angles and
    rates when present (columns ``q_*``, ``qd_*``, ``v_*``, ``*_rad``, ``*_radps`` other than
    gyros and wheel speeds), under their own names.

    Parameters
    ----------
    frame : pandas.DataFrame
        Simulation on the residual's time base (:func:`aligned_simulation`), with ``time_s``.
    brake_delays_s : sequence of float
        Delays of the brake copies [s].
    joints : bool
        Include rider joint columns.

    Returns
    -------
    pandas.DataFrame
        One column per feature, same index as ``frame``.

    Raises
    ------
    ValueError
        No ``time_s``, NaN values, negative delay, or no feature source column at all.
    """
    _require_columns(frame, [TIME], "frame")
    t = _time_base(frame[TIME], "time_s")
    out: dict[str, np.ndarray] = {}

    def col(name):
        return _finite_array(frame[name], name)

    if "speed_mps" in frame.columns:
        v = col("speed_mps")
        out["speed"] = v
        out["speed^2"] = v * v
    for wheel in ("front", "rear"):
        for src, dst in ((f"slip_{wheel}", f"slip_{wheel}"), (f"fz_{wheel}_N", f"fz_{wheel}")):
            if src in frame.columns:
                out[dst] = col(src)
    for wheel in ("front", "rear"):
        if f"fx_{wheel}_N" in frame.columns:
            out[f"fx_{wheel}"] = col(f"fx_{wheel}_N")
    if "brake" in frame.columns:
        b = col("brake")
        out["brake"] = b
        for d in brake_delays_s:
            d = _finite_scalar(d, "brake delay")
            if d < 0:
                raise ValueError(f"brake delays must be >= 0 s, got {d}")
            out[f"brake(t-{d * 1000:g}ms)"] = _delayed(t, b, d)
    if "throttle" in frame.columns:
        out["throttle"] = col("throttle")
    if "pitch_deck_rad" in frame.columns:
        p = col("pitch_deck_rad")
        out["pitch_deck"] = p
        out["pitch_rate"] = _smoothed_derivative(t, p, 0.05)
    if joints:
        for name in frame.columns:
            if name in ("pitch_deck_rad",) or _NON_FEATURES.match(name):
                continue
            if _JOINT.match(name) and pd.api.types.is_numeric_dtype(frame[name]):
                out[name] = col(name)
    if not out:
        raise ValueError(
            "frame has none of the feature sources (speed_mps, slip_*, fz_*_N, fx_*_N, brake, "
            "throttle, pitch_deck_rad, rider joints)"
        )
    return pd.DataFrame(out, index=frame.index)


# --------------------------------------------------------------------------------------------
# statistics helpers
# --------------------------------------------------------------------------------------------
def autocorrelation(x, max_lag: int | None = None) -> np.ndarray:
    """Sample autocorrelation ``rho_k``, ``k = 0..max_lag`` (biased estimator, FFT).

    Parameters
    ----------
    x : array_like
        Series (demeaned internally).
    max_lag : int, optional
        Largest lag [samples]; default ``len(x) - 1``.

    Returns
    -------
    numpy.ndarray
        ``rho[0] = 1``; all zeros after lag 0 when ``x`` is constant.
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    max_lag = n - 1 if max_lag is None else min(int(max_lag), n - 1)
    x = x - x.mean()
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(x, nfft)
    acov = np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1]
    if acov[0] <= 0:
        out = np.zeros(max_lag + 1)
        out[0] = 1.0
        return out
    return acov / acov[0]


def _positive_sum(rho: np.ndarray) -> float:
    """Sum of ``rho[1:]`` up to (excluding) the first non-positive value."""
    r = rho[1:]
    stop = np.flatnonzero(r <= 0)
    end = int(stop[0]) if len(stop) else len(r)
    return float(r[:end].sum())


def effective_sample_size(x, y=None) -> float:
    """Effective number of independent samples of a series (or of a pair for a correlation).

    ``n_eff = n / (1 + 2 sum_k rho_k)`` for one series (variance of the mean), or
    ``n / (1 + 2 sum_k rho_x(k) rho_y(k))`` for the correlation of two series (Bretherton et
    al., J. Climate 12 (1999) 1990-2009, Eq. 31), the sums truncated at the first
    non-positive term (initial positive sequence); clipped to ``[3, n]``.

    Parameters
    ----------
    x, y : array_like
        Series of equal length.

    Returns
    -------
    float
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    max_lag = max(1, n // 4)
    rho = autocorrelation(x, max_lag)
    if y is not None:
        rho = rho * autocorrelation(y, max_lag)
    return float(np.clip(n / (1.0 + 2.0 * _positive_sum(rho)), 3.0, n))


def ljung_box(x, lags: int = 20) -> tuple[float, float]:
    """Ljung-Box portmanteau test of whiteness.

    ``Q = n (n + 2) sum_{k=1..h} rho_k^2 / (n - k)``, compared with chi^2(h)
    (Ljung & Box, Biometrika 65 (1978) 297-303).

    Parameters
    ----------
    x : array_like
        Series (demeaned internally).
    lags : int
        Number of lags ``h``.

    Returns
    -------
    q : float
    p_value : float
        Probability of a ``Q`` at least this large for white noise.
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    h = int(min(lags, n - 2))
    if h < 1:
        raise ValueError(f"Ljung-Box needs more than {lags} samples, got {n}")
    rho = autocorrelation(x, h)[1:]
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, h + 1))))
    return q, float(stats.chi2.sf(q, h))


def sensor_noise(signals: Sequence[str], config=None) -> dict:
    """The sensor error model of each signal, as :func:`residual_structure` takes it.

    Parameters
    ----------
    signals : sequence of str
        Run-format signal names.
    config : scooter_drake.runs.sensors.SensorConfig, optional
        Default: the virtual rig's defaults (AHRS accelerometer, Opal gyroscope, inductive
        tachometer).

    Returns
    -------
    dict of str to ChannelNoise
        Only the signals that have a sensor model (commands and speed are noise-free).
    """
    from scooter_drake.runs.sensors import SensorConfig

    config = config or SensorConfig()
    out = {}
    for name in signals:
        model = config.channel(name) if name in _known_signals() else None
        if model is not None:
            out[name] = model
    return out


def _known_signals() -> tuple[str, ...]:
    from scooter_drake.runs.format import SIGNALS

    return SIGNALS


def _noise_model(value) -> tuple[float, float]:
    """(expected sample noise sd, bias tolerance) of a ChannelNoise or a plain sd."""
    if hasattr(value, "noise_sd") and hasattr(value, "quantisation_step"):
        sd = math.sqrt(value.noise_sd**2 + value.quantisation_step**2 / 12.0)
        tol = abs(value.bias) + 3.0 * value.bias_sd
        return sd, tol
    sd = _finite_scalar(value, "noise_sd value")
    if sd < 0:
        raise ValueError(f"noise sd must be >= 0, got {sd}")
    return sd, 0.0


# --------------------------------------------------------------------------------------------
# 3. residual structure
# --------------------------------------------------------------------------------------------
@dataclass
class StructureReport:
    """Result of :func:`residual_structure` (tidy tables).

    Attributes
    ----------
    signals : pandas.DataFrame
        One row per signal: ``n``, ``mean`` (bias), ``mean_t``, ``mean_p``, ``slope_per_s``
        (drift [unit/s]), ``slope_t``, ``slope_p``, ``rms``, ``sd``, ``noise_sd`` (expected
        sensor sd, NaN when unknown), ``sd_ratio`` (``sd / noise_sd``), ``ljung_box_q``,
        ``ljung_box_p``, ``n_eff``, ``dominant_frequency_hz``, ``dominant_power_share``,
        ``top_feature``, ``top_r``, ``dominant_phase``, ``dominant_phase_share``,
        ``verdict_class`` (``"white"``, ``"white above sensor"``, ``"structured"``),
        ``primary_reason``, ``verdict``.
    correlations : pandas.DataFrame
        One row per signal-feature pair, ranked by ``|r|`` within each signal: ``rank``, ``r``,
        ``p_value`` (i.i.d. samples), ``n_eff``, ``p_value_eff`` (effective sample size),
        ``significant`` (``p_value_eff < alpha / n_features``).
    phases : pandas.DataFrame
        One row per signal-phase: ``n``, ``time_share``, ``ss_share`` (share of the sum of
        squares), ``rms``, ``mean``.
    frequencies : pandas.DataFrame
        One row per significant PSD peak, largest first: ``frequency_hz`` (refined by a
        periodogram search within one Welch bin), ``welch_bin_hz``, ``bandwidth_hz`` (width of
        the group of significant bins), ``power_share`` (of the
        residual's variance, floor removed), ``psd_ratio`` (peak / noise floor).
    steps : pandas.DataFrame
        The verdict's stepwise decomposition: ``signal``, ``step``, ``term``, ``ss_share``
        (share of the sum of squares the term removes), ``p_value``, ``counted``.
    settings : dict
        Parameters used (alpha, lags, fs, segment_s, ...).
    """

    signals: pd.DataFrame
    correlations: pd.DataFrame
    phases: pd.DataFrame
    frequencies: pd.DataFrame
    steps: pd.DataFrame
    settings: dict = field(default_factory=dict)

    def verdict(self, signal: str) -> str:
        """Verdict text of one signal."""
        row = self.signals.loc[self.signals["signal"] == signal]
        if row.empty:
            raise ValueError(f"no signal {signal!r} in the report")
        return str(row["verdict"].iloc[0])

    def summarize(self, top: int = 3) -> str:
        """Plain-text summary: one paragraph per signal.

        Parameters
        ----------
        top : int
            Number of ranked feature correlations listed per signal.

        Returns
        -------
        str
        """
        lines = []
        for _, row in self.signals.iterrows():
            s = row["signal"]
            lines.append(f"{s}: {row['verdict']}")
            noise = (
                f", sensor sd {row['noise_sd']:.3g} (sd ratio {row['sd_ratio']:.2f})"
                if np.isfinite(row["noise_sd"])
                else ""
            )
            lines.append(
                f"  n = {row['n']}, mean {row['mean']:+.3g} (t = {row['mean_t']:.1f}), "
                f"drift {row['slope_per_s']:+.3g}/s (t = {row['slope_t']:.1f}), "
                f"RMS {row['rms']:.3g}, sd {row['sd']:.3g}{noise}"
            )
            lines.append(
                f"  Ljung-Box Q = {row['ljung_box_q']:.1f}, p = {row['ljung_box_p']:.2g}; "
                f"energy mostly in '{row['dominant_phase']}' "
                f"({100 * row['dominant_phase_share']:.0f} % of the sum of squares)"
            )
            peaks = self.frequencies[self.frequencies["signal"] == s]
            if len(peaks):
                txt = ", ".join(
                    f"{p.frequency_hz:g} Hz ({100 * p.power_share:.0f} %)"
                    for p in peaks.head(3).itertuples()
                )
                lines.append(f"  PSD peaks: {txt}")
            corr = self.correlations[self.correlations["signal"] == s].head(top)
            if len(corr):
                txt = ", ".join(
                    f"{c.feature} r = {c.r:+.2f} (p_eff = {c.p_value_eff:.2g})"
                    for c in corr.itertuples()
                )
                lines.append(f"  top correlations: {txt}")
        return "\n".join(lines)


def _fmt_freq(f: float, df: float) -> str:
    digits = max(0, -int(math.floor(math.log10(df)))) if df < 1 else 0
    return f"{round(f, digits):g}"


def _psd_peaks(x, fs, segment_s, noise_sd, alpha, min_power_share):
    """Welch PSD peaks above the noise floor: list of (f, share, ratio, width), df, floor."""
    n = len(x)
    nper = int(min(n, max(16, round(segment_s * fs))))
    f, p = sps.welch(x, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
    df = f[1] - f[0]
    total = float(np.sum(p) * df)
    use = f >= 2 * df  # DC and the first bin hold slow trends: bias/drift/features see those
    if total <= 0 or use.sum() < 3:
        return [], df, 0.0
    k_seg = max(1, (n - nper) // (nper - nper // 2) + 1)
    dof = max(2.0, 2.0 * k_seg * 0.95)  # Hann, 50 % overlap: ~ 1.9 K degrees of freedom
    robust = float(np.median(p[use])) / (stats.chi2.median(dof) / dof)
    floor = robust
    if noise_sd is not None and noise_sd > 0:
        floor = max(robust, 2.0 * noise_sd**2 / fs)
    limit = floor * stats.chi2.ppf(1.0 - alpha / use.sum(), dof) / dof
    sig = use & (p > limit)
    peaks = []
    idx = np.flatnonzero(sig)
    # group contiguous significant bins (+ one Hann-leakage bin each side)
    groups: list[list[int]] = []
    for i in idx:
        if groups and i - groups[-1][-1] <= 2:
            groups[-1].append(i)
        else:
            groups.append([i])
    first = int(np.flatnonzero(use)[0])
    for g in groups:
        lo, hi = max(g[0] - 1, first), min(g[-1] + 1, len(p) - 1)
        band = slice(lo, hi + 1)
        k = lo + int(np.argmax(p[band]))
        power = float(np.sum(np.maximum(p[band] - floor, 0.0)) * df)
        share = power / total
        if share >= min_power_share:
            width = float((g[-1] - g[0] + 1) * df)
            peaks.append((float(f[k]), share, float(p[k] / floor), width))
    peaks.sort(key=lambda q: -q[1])
    return peaks, df, floor


def _refine_frequency(t: np.ndarray, x: np.ndarray, f0: float, df: float) -> float:
    """Frequency in ``[f0 - df, f0 + df]`` maximising the periodogram ``|sum x e^(-iwt)|^2``."""
    grid = np.linspace(max(f0 - df, 1e-6), f0 + df, 81)
    power = [abs(np.sum(x * np.exp(-2j * np.pi * f * t))) for f in grid]
    return float(grid[int(np.argmax(power))])


def _lstsq_sse(y: np.ndarray, z: np.ndarray) -> tuple[float, np.ndarray]:
    coef, *_ = np.linalg.lstsq(z, y, rcond=None)
    e = y - z @ coef
    return float(e @ e), coef


def _partial_f_p(r, z_small, z_big, sse_small=None) -> tuple[float, float, np.ndarray]:
    """p-value of the partial F-test of ``z_big`` against the nested ``z_small`` (n_eff)."""
    if sse_small is None:
        sse_small = float(r @ r) if z_small is None else _lstsq_sse(r, z_small)[0]
    sse_big, coef = _lstsq_sse(r, z_big)
    q = z_big.shape[1] - (0 if z_small is None else z_small.shape[1])
    e = r - z_big @ coef
    dof = effective_sample_size(e) - z_big.shape[1]
    if sse_big <= 1e-300 * max(sse_small, 1.0):
        return 0.0, sse_big, coef
    if dof <= 1:
        return 1.0, sse_big, coef
    fstat = ((sse_small - sse_big) / q) / (sse_big / dof)
    return float(stats.f.sf(fstat, q, dof)), sse_big, coef


def _stepwise(r, candidates, alpha, max_terms):
    """Greedy forward selection of the terms explaining the residual's sum of squares.

    Each step adds the candidate (one or two regressors, no intercept unless the candidate is
    the constant) whose joint least-squares refit removes most of the sum of squares; it is
    accepted when its partial F-test, with the effective sample size of the new model's
    residual, gives ``p < alpha / n_candidates`` (Bonferroni). A feature (name starting with
    ``feature:``) is admissible only if it is also significant beyond a constant (same test
    of ``[chosen, 1, f]`` against ``[chosen, 1]``), so that a nearly constant feature (a
    normal load) cannot pass for a bias.
    """
    ss0 = float(r @ r)
    chosen: list[str] = []
    cols: list[np.ndarray] = []
    sse = ss0
    steps = []
    m = len(candidates)
    if ss0 <= 0:
        return steps
    for _ in range(max_terms):
        ones = np.ones((len(r), 1))
        with_const = np.column_stack([*cols, ones]) if cols else ones
        sse_const = _lstsq_sse(r, with_const)[0]
        best = None
        for name, z in candidates.items():
            if name in chosen:
                continue
            zz = np.column_stack([*cols, *z.T]) if cols else z
            new_sse, coef = _lstsq_sse(r, zz)
            if best is not None and new_sse >= best[1]:
                continue
            if name.startswith("feature:") and "bias" not in chosen:
                p_c, _, _ = _partial_f_p(r, with_const, np.column_stack([with_const, z]), sse_const)
                if p_c >= alpha / m:
                    continue
            best = (name, new_sse, zz, coef, z.shape[1])
        if best is None:
            break
        name, new_sse, zz, coef, q = best
        prev = np.column_stack(cols) if cols else None
        p, _, _ = _partial_f_p(r, prev, zz, sse)
        if p >= alpha / m:
            break
        steps.append(
            {"term": name, "ss_share": (sse - new_sse) / ss0, "p_value": p, "coef": coef[-q:]}
        )
        chosen.append(name)
        cols.extend(z.T)
        sse = new_sse
    return steps


def residual_structure(
    residual: pd.DataFrame | pd.Series,
    time=None,
    phases=None,
    features: pd.DataFrame | None = None,
    noise_sd: Mapping | None = None,
    fs: float | None = None,
    *,
    alpha: float = 0.01,
    lags: int = 20,
    segment_s: float = 4.0,
    min_power_share: float = 0.05,
    sd_tolerance: float = 1.2,
    max_terms: int = 3,
) -> StructureReport:
    """Bias, drift, frequencies, phase energy, whiteness, feature correlations and a verdict.

    Per signal ``r`` (measured - simulated):

    * **bias**: mean, with a t-test on the effective sample size
      (:func:`effective_sample_size`);
    * **drift**: slope of a least-squares line against time [unit/s], t-test likewise;
    * **dominant frequencies**: Welch PSD (Hann, ``segment_s`` segments, 50 % overlap); the
      noise floor is the larger of the median PSD (chi^2-corrected) and the sensor's white
      level ``2 sd^2 / fs``; a peak is a group of bins above the floor's chi^2 quantile at
      ``1 - alpha / n_bins`` holding at least ``min_power_share`` of the variance (bins below
      ``2 / segment_s`` Hz excluded: slow content is bias, drift or a feature); a narrow peak
      (bandwidth <= max(f / 4, 2 bins)) with >= 25 % of the variance that a stationary
      sinusoid does not fit (a ringing after the onset) is still a reason;
    * **energy per phase**: share of the sum of squares and RMS in each phase;
    * **whiteness**: Ljung-Box over ``lags`` lags; the sd (about the mean) against the
      sensor's expected sd ``sqrt(noise_sd^2 + step^2 / 12)`` (``noise_sd`` entries may be
      :class:`~scooter_drake.runs.sensors.ChannelNoise` or a plain sd); the sd exceeds it
      when ``sd / noise_sd > sd_tolerance`` and a chi^2 variance test gives ``p < alpha``;
    * **correlations** with every feature: Pearson ``r``, its p-value for i.i.d. samples
      and with the effective sample size of the pair (the one that counts: residuals and
      features are both autocorrelated).

    The **verdict** comes from a greedy forward decomposition of the sum of squares
    (``sum r^2``) over the candidate terms: bias (a constant), drift (centred time), the
    sinusoid (cos, sin) of each PSD peak, and each feature (uncentred, so that a residual
    ``c v^2`` is explained by ``v^2`` alone rather than by its mean). A term is accepted when
    its partial F-test with the effective sample size gives ``p < alpha / n_candidates``, up
    to ``max_terms`` terms, largest first; the first is ``primary_reason``. A bias not
    significantly beyond the sensor's bias (``|mean| <= |bias| + 3 bias_sd + t_crit se`` for
    a ChannelNoise) is noted but does not count as structure. Then:

    * no counted term, Ljung-Box ``p >= alpha`` and sd at the sensor level:
      ``"white noise at the sensor level"`` (``"white noise (sensor level unknown)"`` without
      ``noise_sd``);
    * same but the sd above the sensor's: ``"white noise above the sensor level (...)"``;
    * otherwise ``"structured: <reasons>"``, e.g. ``"structured: bias (+0.0053, t = 6.1)"``,
      ``"structured: dominant frequency 2 Hz (80 % of the variance)"``,
      ``"structured: correlated with speed^2 (r = +0.99)"``, or ``"structured: autocorrelated
      (Ljung-Box p = ...), no single term explains it"``; when a phase holds >= 50 % of the sum
      of squares in at most half its share of the samples this is appended as
      ``"energy concentrated in 'braking onset' (...)"``.

    Parameters
    ----------
    residual : pandas.DataFrame or pandas.Series
        Residual per signal (columns; ``time_s`` / ``t_rel_s`` columns are ignored), e.g. the
        output of :func:`residual_series`. A Series is one signal (its name).
    time : array_like, optional
        Sample times [s], uniform; default ``residual["time_s"]``.
    phases : array_like, optional
        Phase label of every sample (:func:`phase_labels`); no phase table without it.
    features : pandas.DataFrame, optional
        Feature library on the same rows (:func:`correlation_features`).
    noise_sd : dict, optional
        Signal -> expected sensor noise (ChannelNoise or sd [signal unit]);
        :func:`sensor_noise` gives the rig's defaults.
    fs : float, optional
        Sampling rate [Hz]; default ``1 / median(diff(time))``.
    alpha : float
        Significance level of every test (before Bonferroni corrections).
    lags : int
        Ljung-Box lags.
    segment_s : float
        Welch segment length [s] (frequency resolution ``1 / segment_s``).
    min_power_share : float
        Smallest variance share of a reported PSD peak.
    sd_tolerance : float
        Largest ``sd / noise_sd`` still "at the sensor level" (nominal sensor sds are
        approximate: vibration adds to them).
    max_terms : int
        Largest number of terms in the verdict's decomposition.

    Returns
    -------
    StructureReport

    Raises
    ------
    ValueError
        Mismatched lengths, NaN values, non-uniform or non-increasing time, too few samples.
    """
    if isinstance(residual, pd.Series):
        name = residual.name if residual.name is not None else "residual"
        res = residual.to_frame(name=str(name))
    elif isinstance(residual, pd.DataFrame):
        res = residual
    else:
        raise ValueError("residual must be a pandas DataFrame or Series")
    if time is None:
        if TIME not in res.columns:
            raise ValueError("give time or a residual with a 'time_s' column")
        time = res[TIME]
    signals = [c for c in res.columns if c not in (TIME, T_REL)]
    if not signals:
        raise ValueError("residual has no signal column")
    t = _time_base(time, "time")
    n = len(t)
    if len(res) != n:
        raise ValueError(f"time has {n} samples but residual has {len(res)}")
    if n < max(3 * lags, 64):
        raise ValueError(f"residual_structure needs >= {max(3 * lags, 64)} samples, got {n}")
    dts = np.diff(t)
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 0.01 * dt:
        raise ValueError("time must be uniformly sampled (within 1 % of the median step)")
    fs = 1.0 / dt if fs is None else _finite_scalar(fs, "fs")
    if fs <= 0:
        raise ValueError(f"fs must be > 0, got {fs}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    noise_sd = dict(noise_sd or {})

    if phases is not None:
        ph = np.asarray(pd.Series(phases).astype(object).to_numpy())
        if len(ph) != n:
            raise ValueError(f"phases has {len(ph)} labels, residual {n} samples")
        if pd.isna(ph).any():
            raise ValueError("phases has missing labels")
    else:
        ph = None
    feat = None
    if features is not None:
        if not isinstance(features, pd.DataFrame):
            raise ValueError("features must be a pandas DataFrame of named features")
        if len(features) != n:
            raise ValueError(f"features has {len(features)} rows, residual {n} samples")
        feat = {c: _finite_array(features[c], f"feature {c}") for c in features.columns}
        feat = {c: x for c, x in feat.items() if np.ptp(x) > 0}  # constants carry nothing

    rows, corr_rows, phase_rows, freq_rows, step_rows = [], [], [], [], []
    tc = t - t.mean()
    for s in signals:
        r = _finite_array(res[s], f"residual {s}")
        mean = float(r.mean())
        sd = float(r.std(ddof=1))
        rms = float(np.sqrt(np.mean(r * r)))
        d = r - mean
        n_eff = effective_sample_size(r)
        se = sd / math.sqrt(n_eff) if sd > 0 else 0.0
        mean_t = mean / se if se > 0 else (0.0 if mean == 0 else math.inf)
        mean_p = float(2 * stats.t.sf(abs(mean_t), max(n_eff - 1, 1)))
        slope = float(tc @ d / (tc @ tc))
        e = d - slope * tc
        n_eff_e = effective_sample_size(e)
        s_e = math.sqrt(float(e @ e) / max(n - 2, 1))
        se_slope = s_e / math.sqrt(float(tc @ tc)) * math.sqrt(n / n_eff_e)
        slope_t = slope / se_slope if se_slope > 0 else (0.0 if slope == 0 else math.inf)
        slope_p = float(2 * stats.t.sf(abs(slope_t), max(n_eff_e - 2, 1)))
        q, lb_p = ljung_box(r, lags)

        expected_sd, bias_tol = (math.nan, 0.0)
        if s in noise_sd and noise_sd[s] is not None:
            expected_sd, bias_tol = _noise_model(noise_sd[s])
            if expected_sd == 0:
                expected_sd = math.nan
        sd_ratio = sd / expected_sd if np.isfinite(expected_sd) else math.nan
        excess = False
        if np.isfinite(sd_ratio) and sd_ratio > sd_tolerance:
            chi = (n_eff - 1) * sd_ratio**2
            excess = bool(stats.chi2.sf(chi, max(n_eff - 1, 1)) < alpha)

        sensor_sd = expected_sd if np.isfinite(expected_sd) else None
        peaks, df_hz, _floor = _psd_peaks(d, fs, segment_s, sensor_sd, alpha, min_power_share)
        refined = {pk[0]: _refine_frequency(t, d, pk[0], df_hz) for pk in peaks}
        for f_hz, share, ratio, width in peaks:
            freq_rows.append(
                {
                    "signal": s,
                    "frequency_hz": refined[f_hz],
                    "welch_bin_hz": f_hz,
                    "bandwidth_hz": width,
                    "power_share": share,
                    "psd_ratio": ratio,
                }
            )

        # phase energy
        dom_phase, dom_share, dom_time = "", math.nan, math.nan
        if ph is not None:
            ss = float(r @ r)
            present = [p for p in PHASES if np.any(ph == p)]
            present += sorted({str(p) for p in ph} - set(PHASES))
            best = None
            for p in present:
                m = ph == p
                ssp = float(r[m] @ r[m])
                share = ssp / ss if ss > 0 else math.nan
                phase_rows.append(
                    {
                        "signal": s,
                        "phase": p,
                        "n": int(m.sum()),
                        "time_share": float(m.mean()),
                        "ss_share": share,
                        "rms": math.sqrt(ssp / m.sum()),
                        "mean": float(r[m].mean()),
                    }
                )
                if best is None or share > best[1]:
                    best = (p, share, float(m.mean()))
            dom_phase, dom_share, dom_time = best

        # correlations
        top_feature, top_r = "", math.nan
        if feat:
            pairs = []
            for c, x in feat.items():
                if sd == 0:
                    rr, p_iid = 0.0, 1.0
                else:
                    rr, p_iid = stats.pearsonr(r, x)
                    rr, p_iid = float(rr), float(p_iid)
                ne = effective_sample_size(r, x)
                p_eff = _pearson_p(rr, ne)
                pairs.append((c, rr, p_iid, ne, p_eff))
            pairs.sort(key=lambda z: -abs(z[1]))
            for k, (c, rr, p_iid, ne, p_eff) in enumerate(pairs, start=1):
                corr_rows.append(
                    {
                        "signal": s,
                        "feature": c,
                        "rank": k,
                        "r": rr,
                        "p_value": p_iid,
                        "n_eff": ne,
                        "p_value_eff": p_eff,
                        "significant": bool(p_eff < alpha / len(pairs)),
                    }
                )
            top_feature, top_r = pairs[0][0], pairs[0][1]

        # verdict: stepwise decomposition of the sum of squares
        candidates: dict[str, np.ndarray] = {
            "bias": np.ones((n, 1)),
            "drift": tc[:, None],
        }
        for f_hz, *_ in peaks[:3]:
            w = 2 * np.pi * refined[f_hz] * t
            candidates[f"freq:{f_hz}"] = np.column_stack([np.cos(w), np.sin(w)])
        for c, x in (feat or {}).items():
            candidates[f"feature:{c}"] = x[:, None]
        steps = _stepwise(r, candidates, alpha, max_terms)
        reasons, notes = [], []
        for k, st in enumerate(steps, start=1):
            term = st["term"]
            counted = True
            if term == "bias":
                b = float(st["coef"][0])
                txt = f"bias ({b:+.3g}, t = {mean_t:.1f})"
                t_crit = float(stats.t.ppf(1 - alpha / 2, max(n_eff - 1, 1)))
                if bias_tol > 0 and abs(b) <= bias_tol + t_crit * se:
                    counted = False
                    notes.append(f"bias {b:+.3g} within the sensor's bias ({bias_tol:.3g})")
            elif term == "drift":
                txt = f"drift ({float(st['coef'][0]):+.3g} per s, t = {slope_t:.1f})"
            elif term.startswith("freq:"):
                f_hz = float(term[5:])
                share = next(pk[1] for pk in peaks if pk[0] == f_hz)
                txt = (
                    f"dominant frequency {_fmt_freq(refined[f_hz], df_hz)} Hz "
                    f"({100 * share:.0f} % of the variance)"
                )
            else:
                c = term[len("feature:") :]
                rr = next(
                    row["r"] for row in corr_rows if row["signal"] == s and row["feature"] == c
                )
                txt = f"correlated with {c} (r = {rr:+.2f})"
            step_rows.append(
                {
                    "signal": s,
                    "step": k,
                    "term": term,
                    "ss_share": st["ss_share"],
                    "p_value": st["p_value"],
                    "counted": counted,
                }
            )
            if counted:
                reasons.append(txt)
        # a significant PSD peak the sinusoid fit did not take (e.g. a transient ringing)
        taken = {st["term"] for st in steps}
        for f_hz, share, _ratio, width in peaks:
            narrow = width <= max(0.25 * f_hz, 2 * df_hz)
            if f"freq:{f_hz}" not in taken and share >= 0.25 and narrow:
                reasons.append(
                    f"dominant frequency {_fmt_freq(f_hz, df_hz)} Hz "
                    f"({100 * share:.0f} % of the variance, transient)"
                )
        white = lb_p >= alpha
        if not reasons and not white:
            reasons.append(f"autocorrelated (Ljung-Box p = {lb_p:.2g}), no single term explains it")
        if reasons:
            if (
                ph is not None
                and dom_share >= 0.5
                and dom_share >= 2.0 * dom_time
                and len(set(ph)) > 1
            ):
                reasons.append(
                    f"energy concentrated in '{dom_phase}' ({100 * dom_share:.0f} % of the sum "
                    f"of squares in {100 * dom_time:.0f} % of the samples)"
                )
            if excess:
                reasons.append(f"sd {sd_ratio:.1f} x the sensor's noise sd")
            verdict_class = "structured"
            verdict = "structured: " + "; ".join(reasons)
            primary = reasons[0]
        elif excess:
            verdict_class = "white above sensor"
            verdict = f"white noise above the sensor level (sd = {sd_ratio:.1f} x sensor noise sd)"
            primary = verdict
        else:
            verdict_class = "white"
            verdict = (
                "white noise at the sensor level"
                if np.isfinite(expected_sd)
                else "white noise (sensor level unknown)"
            )
            primary = verdict
        if notes:
            verdict += " [" + "; ".join(notes) + "]"
        rows.append(
            {
                "signal": s,
                "n": n,
                "mean": mean,
                "mean_t": mean_t,
                "mean_p": mean_p,
                "slope_per_s": slope,
                "slope_t": slope_t,
                "slope_p": slope_p,
                "rms": rms,
                "sd": sd,
                "noise_sd": expected_sd,
                "sd_ratio": sd_ratio,
                "ljung_box_q": q,
                "ljung_box_p": lb_p,
                "n_eff": n_eff,
                "dominant_frequency_hz": refined[peaks[0][0]] if peaks else math.nan,
                "dominant_power_share": peaks[0][1] if peaks else 0.0,
                "top_feature": top_feature,
                "top_r": top_r,
                "dominant_phase": dom_phase,
                "dominant_phase_share": dom_share,
                "verdict_class": verdict_class,
                "primary_reason": primary,
                "verdict": verdict,
            }
        )

    def table(rows_, cols):
        return pd.DataFrame(rows_, columns=cols)

    return StructureReport(
        signals=pd.DataFrame(rows),
        correlations=table(
            corr_rows,
            ["signal", "feature", "rank", "r", "p_value", "n_eff", "p_value_eff", "significant"],
        ),
        phases=table(phase_rows, ["signal", "phase", "n", "time_share", "ss_share", "rms", "mean"]),
        frequencies=table(
            freq_rows,
            [
                "signal",
                "frequency_hz",
                "welch_bin_hz",
                "bandwidth_hz",
                "power_share",
                "psd_ratio",
            ],
        ),
        steps=table(step_rows, ["signal", "step", "term", "ss_share", "p_value", "counted"]),
        settings={
            "alpha": alpha,
            "lags": lags,
            "fs": fs,
            "segment_s": segment_s,
            "min_power_share": min_power_share,
            "sd_tolerance": sd_tolerance,
            "max_terms": max_terms,
        },
    )


def _pearson_p(r: float, n_eff: float) -> float:
    """Two-sided p-value of a Pearson r with ``n_eff`` independent samples (t-test)."""
    dof = n_eff - 2
    if dof <= 0:
        return 1.0
    if abs(r) >= 1:
        return 0.0
    tt = r * math.sqrt(dof / (1 - r * r))
    return float(2 * stats.t.sf(abs(tt), dof))


def _run_frame(run) -> tuple[pd.DataFrame, float]:
    """(data, t_b) of a PreparedRun-like object (``.data``, ``.t_brake_s``) or a (frame, t_b)."""
    if isinstance(run, tuple) and len(run) == 2:
        return run[0], _finite_scalar(run[1], "t_b")
    data = getattr(run, "data", None)
    t_b = getattr(run, "t_brake_s", None)
    if not isinstance(data, pd.DataFrame) or t_b is None:
        raise ValueError("run must have .data (DataFrame) and .t_brake_s, or be (frame, t_b)")
    return data, _finite_scalar(t_b, "run.t_brake_s")


def residual_report(
    run,
    simulated: pd.DataFrame,
    signals: Sequence[str] | None,
    t_b_sim: float,
    *,
    return_report: bool = False,
    **kwargs,
):
    """One-call residual structure of a run against its simulation (per-signal table).

    :func:`residual_series` over the whole overlap, phases from the aligned simulation
    (:func:`phase_labels` at the measured ``t_b``), :func:`correlation_features` of the aligned
    simulation, the rig's default sensor noise (:func:`sensor_noise`), then
    :func:`residual_structure`.

    Parameters
    ----------
    run : PreparedRun-like or tuple
        Object with ``data`` (measured DataFrame, body signals on the vehicle clock, ideally
        unfiltered) and ``t_brake_s`` [s]; or a ``(frame, t_b)`` tuple.
    simulated : pandas.DataFrame
        The simulation of the same maneuver (states and inputs as columns).
    signals : sequence of str or None
        Signals to analyse (``None``: all common ones); those missing in either frame are
        skipped.
    t_b_sim : float
        Braking onset of the simulation [s].
    return_report : bool
        Also return the full :class:`StructureReport`.
    **kwargs
        Passed to :func:`residual_structure` (``alpha``, ``lags``, ...).

    Returns
    -------
    pandas.DataFrame or (pandas.DataFrame, StructureReport)
        :attr:`StructureReport.signals` (a plain table: safe to ``pd.concat`` across runs),
        and the report when ``return_report``.

    Raises
    ------
    ValueError
        No common signal, or the checks of the underlying functions.
    """
    data, t_b = _run_frame(run)
    if signals is not None:
        signals = [s for s in signals if s in data.columns and s in simulated.columns]
        if not signals:
            raise ValueError("none of the signals is in both the run and the simulation")
    res = residual_series(data, simulated, signals, t_b, t_b_sim)
    sim = aligned_simulation(data, simulated, t_b, t_b_sim)
    phases = phase_labels(sim, t_b) if "speed_mps" in sim.columns else None
    features = correlation_features(sim)
    names = res.attrs["signals"]
    report = residual_structure(res, res[TIME], phases, features, sensor_noise(names), **kwargs)
    table = report.signals.copy()
    return (table, report) if return_report else table
