"""What structure a residual holds: bias, drift, dominant frequencies, energy per phase,
whiteness, feature correlations and a verdict (:func:`residual_structure`).

Per signal ``r`` (measured - simulated, in the signal's SI unit):

* **bias**: mean, with a t-test on the effective sample size
  (:func:`~scooter_drake.diagnosis.significance.effective_sample_size`);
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

The result is a :class:`~scooter_drake.diagnosis.structure_report.StructureReport`;
:func:`~scooter_drake.diagnosis.sensor_level.sensor_noise` gives the rig's sensor error model
per signal (the ``noise_sd`` argument).
Pure numpy / scipy / pandas (no Drake).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from ._signals import T_REL, TIME, finite_array, finite_scalar, time_base
from .phases import PHASES
from .sensor_level import noise_model
from .significance import (
    effective_sample_size,
    format_frequency,
    ljung_box,
    pearson_p_value,
    psd_peaks,
    refine_frequency,
    stepwise_decomposition,
)
from .structure_report import (
    CORRELATION_COLUMNS,
    FREQUENCY_COLUMNS,
    PHASE_COLUMNS,
    STEP_COLUMNS,
    StructureReport,
)

__all__ = ["residual_structure"]

# StructureReport table -> its columns
_TABLE_COLUMNS = {
    "correlations": CORRELATION_COLUMNS,
    "phases": PHASE_COLUMNS,
    "frequencies": FREQUENCY_COLUMNS,
    "steps": STEP_COLUMNS,
}


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Settings:
    """Parameters of :func:`residual_structure` (``StructureReport.settings``)."""

    alpha: float
    lags: int
    fs: float  # sampling rate [Hz]
    segment_s: float  # Welch segment length [s]
    min_power_share: float
    sd_tolerance: float
    max_terms: int


def _residual_columns(residual, time) -> tuple[pd.DataFrame, list[str], np.ndarray]:
    """(residual frame, signal columns, time base [s]) of a residual DataFrame or Series."""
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
    return res, signals, time_base(time, "time")


def _sampling_rate(t: np.ndarray, n_rows: int, lags: int, fs, alpha: float) -> float:
    """Sampling rate [Hz] after checking length, uniform sampling, ``fs`` and ``alpha``."""
    n = len(t)
    if n_rows != n:
        raise ValueError(f"time has {n} samples but residual has {n_rows}")
    if n < max(3 * lags, 64):
        raise ValueError(f"residual_structure needs >= {max(3 * lags, 64)} samples, got {n}")
    dts = np.diff(t)
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) > 0.01 * dt:
        raise ValueError("time must be uniformly sampled (within 1 % of the median step)")
    fs = 1.0 / dt if fs is None else finite_scalar(fs, "fs")
    if fs <= 0:
        raise ValueError(f"fs must be > 0, got {fs}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    return fs


def _phase_array(phases, n: int) -> np.ndarray | None:
    """Phase labels as an object array of ``n`` labels (None without phases)."""
    if phases is None:
        return None
    ph = np.asarray(pd.Series(phases).astype(object).to_numpy())
    if len(ph) != n:
        raise ValueError(f"phases has {len(ph)} labels, residual {n} samples")
    if pd.isna(ph).any():
        raise ValueError("phases has missing labels")
    return ph


def _feature_arrays(features, n: int) -> dict[str, np.ndarray] | None:
    """Non-constant feature columns by name (None without features)."""
    if features is None:
        return None
    if not isinstance(features, pd.DataFrame):
        raise ValueError("features must be a pandas DataFrame of named features")
    if len(features) != n:
        raise ValueError(f"features has {len(features)} rows, residual {n} samples")
    feat = {c: finite_array(features[c], f"feature {c}") for c in features.columns}
    return {c: x for c, x in feat.items() if np.ptp(x) > 0}  # constants carry nothing


# --------------------------------------------------------------------------------------------
# per-signal statistics
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Moments:
    """Bias and drift of one residual [signal unit, per s for the slope], with t-tests."""

    mean: float
    sd: float
    rms: float
    n_eff: float
    se: float  # standard error of the mean (effective sample size)
    mean_t: float
    mean_p: float
    slope: float
    slope_t: float
    slope_p: float
    d: np.ndarray  # residual minus its mean
    tc: np.ndarray  # centred time [s]


def _moments(r: np.ndarray, t: np.ndarray) -> _Moments:
    """Mean and least-squares slope of ``r`` against ``t``, t-tested on the effective n."""
    n = len(t)
    tc = t - t.mean()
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
    return _Moments(mean, sd, rms, n_eff, se, mean_t, mean_p, slope, slope_t, slope_p, d, tc)


def _sensor_level(noise, m: _Moments, cfg: _Settings) -> tuple[float, float, float, bool]:
    """(expected sensor sd, bias tolerance, sd ratio, sd significantly above the sensor's)."""
    expected_sd, bias_tol = (math.nan, 0.0)
    if noise is not None:
        expected_sd, bias_tol = noise_model(noise)
        if expected_sd == 0:
            expected_sd = math.nan
    sd_ratio = m.sd / expected_sd if np.isfinite(expected_sd) else math.nan
    excess = False
    if np.isfinite(sd_ratio) and sd_ratio > cfg.sd_tolerance:
        chi = (m.n_eff - 1) * sd_ratio**2
        excess = bool(stats.chi2.sf(chi, max(m.n_eff - 1, 1)) < cfg.alpha)
    return expected_sd, bias_tol, sd_ratio, excess


def _frequency_rows(s: str, peaks, refined: dict) -> list[dict]:
    """Rows of the frequency table for the PSD peaks of signal ``s``."""
    return [
        {
            "signal": s,
            "frequency_hz": refined[f_hz],
            "welch_bin_hz": f_hz,
            "bandwidth_hz": width,
            "power_share": share,
            "psd_ratio": ratio,
        }
        for f_hz, share, ratio, width in peaks
    ]


def _phase_energy(s: str, r: np.ndarray, ph) -> tuple[list[dict], tuple[str, float, float]]:
    """Phase-table rows and (dominant phase, its share of the sum of squares, of the time)."""
    if ph is None:
        return [], ("", math.nan, math.nan)
    ss = float(r @ r)
    present = [p for p in PHASES if np.any(ph == p)]
    present += sorted({str(p) for p in ph} - set(PHASES))
    rows, best = [], None
    for p in present:
        m = ph == p
        ssp = float(r[m] @ r[m])
        share = ssp / ss if ss > 0 else math.nan
        rows.append(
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
    return rows, best


def _feature_correlations(s: str, r: np.ndarray, sd: float, feat, alpha: float) -> list[dict]:
    """Correlation-table rows of signal ``s``, ranked by ``|r|`` (empty without features)."""
    if not feat:
        return []
    pairs = []
    for c, x in feat.items():
        if sd == 0:
            rr, p_iid = 0.0, 1.0
        else:
            rr, p_iid = stats.pearsonr(r, x)
            rr, p_iid = float(rr), float(p_iid)
        ne = effective_sample_size(r, x)
        pairs.append((c, rr, p_iid, ne, pearson_p_value(rr, ne)))
    pairs.sort(key=lambda z: -abs(z[1]))
    return [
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
        for k, (c, rr, p_iid, ne, p_eff) in enumerate(pairs, start=1)
    ]


# --------------------------------------------------------------------------------------------
# verdict
# --------------------------------------------------------------------------------------------
def _candidate_terms(t: np.ndarray, m: _Moments, peaks, refined: dict, feat) -> dict:
    """Regressors of the stepwise decomposition: bias, drift, top-3 sinusoids, features."""
    n = len(t)
    candidates: dict[str, np.ndarray] = {
        "bias": np.ones((n, 1)),
        "drift": m.tc[:, None],
    }
    for f_hz, *_ in peaks[:3]:
        w = 2 * np.pi * refined[f_hz] * t
        candidates[f"freq:{f_hz}"] = np.column_stack([np.cos(w), np.sin(w)])
    for c, x in (feat or {}).items():
        candidates[f"feature:{c}"] = x[:, None]
    return candidates


def _bias_within_sensor(b: float, m: _Moments, bias_tol: float, alpha: float) -> bool:
    """True when a fitted bias ``b`` is not significantly beyond the sensor's own bias."""
    t_crit = float(stats.t.ppf(1 - alpha / 2, max(m.n_eff - 1, 1)))
    return bias_tol > 0 and abs(b) <= bias_tol + t_crit * m.se


def _step_text(term: str, coef, m: _Moments, spectrum, corr_rows: list[dict]) -> str:
    """The reason a counted term of the decomposition gives in the verdict."""
    peaks, df_hz, refined = spectrum
    if term == "bias":
        return f"bias ({float(coef[0]):+.3g}, t = {m.mean_t:.1f})"
    if term == "drift":
        return f"drift ({float(coef[0]):+.3g} per s, t = {m.slope_t:.1f})"
    if term.startswith("freq:"):
        f_hz = float(term[5:])
        share = next(pk[1] for pk in peaks if pk[0] == f_hz)
        return (
            f"dominant frequency {format_frequency(refined[f_hz], df_hz)} Hz "
            f"({100 * share:.0f} % of the variance)"
        )
    c = term[len("feature:") :]
    rr = next(row["r"] for row in corr_rows if row["feature"] == c)
    return f"correlated with {c} (r = {rr:+.2f})"


def _transient_peaks(steps: list[dict], peaks, df_hz: float) -> list[str]:
    """Reasons for significant narrow PSD peaks the sinusoid fit did not take (a ringing)."""
    taken = {st["term"] for st in steps}
    reasons = []
    for f_hz, share, _ratio, width in peaks:
        narrow = width <= max(0.25 * f_hz, 2 * df_hz)
        if f"freq:{f_hz}" not in taken and share >= 0.25 and narrow:
            reasons.append(
                f"dominant frequency {format_frequency(f_hz, df_hz)} Hz "
                f"({100 * share:.0f} % of the variance, transient)"
            )
    return reasons


def _decomposition(s, r, t, m: _Moments, feat, spectrum, corr_rows, bias_tol, cfg: _Settings):
    """Step-table rows, reasons and notes of the stepwise decomposition of signal ``s``."""
    peaks, df_hz, refined = spectrum
    candidates = _candidate_terms(t, m, peaks, refined, feat)
    steps = stepwise_decomposition(r, candidates, cfg.alpha, cfg.max_terms)
    rows, reasons, notes = [], [], []
    for k, st in enumerate(steps, start=1):
        term = st["term"]
        counted = True
        if term == "bias":
            b = float(st["coef"][0])
            if _bias_within_sensor(b, m, bias_tol, cfg.alpha):
                counted = False
                notes.append(f"bias {b:+.3g} within the sensor's bias ({bias_tol:.3g})")
        rows.append(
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
            reasons.append(_step_text(term, st["coef"], m, spectrum, corr_rows))
    reasons += _transient_peaks(steps, peaks, df_hz)
    return rows, reasons, notes


def _verdict(reasons, notes, lb_p, level, ph, dominant, alpha) -> tuple[str, str, str]:
    """(verdict class, verdict text, primary reason) of one signal."""
    expected_sd, _bias_tol, sd_ratio, excess = level
    dom_phase, dom_share, dom_time = dominant
    reasons = list(reasons)
    white = lb_p >= alpha
    if not reasons and not white:
        reasons.append(f"autocorrelated (Ljung-Box p = {lb_p:.2g}), no single term explains it")
    if reasons:
        if ph is not None and dom_share >= 0.5 and dom_share >= 2.0 * dom_time and len(set(ph)) > 1:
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
    return verdict_class, verdict, primary


def _analyse_signal(s: str, r: np.ndarray, t: np.ndarray, ph, feat, noise, cfg: _Settings):
    """(signal-table row, {table name: rows}) of one residual signal ``s``."""
    m = _moments(r, t)
    q, lb_p = ljung_box(r, cfg.lags)
    level = _sensor_level(noise, m, cfg)
    expected_sd, bias_tol, sd_ratio, _excess = level
    sensor_sd = expected_sd if np.isfinite(expected_sd) else None
    peaks, df_hz, _floor = psd_peaks(
        m.d, cfg.fs, cfg.segment_s, sensor_sd, cfg.alpha, cfg.min_power_share
    )
    refined = {pk[0]: refine_frequency(t, m.d, pk[0], df_hz) for pk in peaks}
    phase_rows, dominant = _phase_energy(s, r, ph)
    corr_rows = _feature_correlations(s, r, m.sd, feat, cfg.alpha)
    spectrum = (peaks, df_hz, refined)
    step_rows, reasons, notes = _decomposition(s, r, t, m, feat, spectrum, corr_rows, bias_tol, cfg)
    verdict_class, verdict, primary = _verdict(reasons, notes, lb_p, level, ph, dominant, cfg.alpha)
    row = {
        "signal": s,
        "n": len(t),
        "mean": m.mean,
        "mean_t": m.mean_t,
        "mean_p": m.mean_p,
        "slope_per_s": m.slope,
        "slope_t": m.slope_t,
        "slope_p": m.slope_p,
        "rms": m.rms,
        "sd": m.sd,
        "noise_sd": expected_sd,
        "sd_ratio": sd_ratio,
        "ljung_box_q": q,
        "ljung_box_p": lb_p,
        "n_eff": m.n_eff,
        "dominant_frequency_hz": refined[peaks[0][0]] if peaks else math.nan,
        "dominant_power_share": peaks[0][1] if peaks else 0.0,
        "top_feature": corr_rows[0]["feature"] if corr_rows else "",
        "top_r": corr_rows[0]["r"] if corr_rows else math.nan,
        "dominant_phase": dominant[0],
        "dominant_phase_share": dominant[1],
        "verdict_class": verdict_class,
        "primary_reason": primary,
        "verdict": verdict,
    }
    tables = {
        "correlations": corr_rows,
        "phases": phase_rows,
        "frequencies": _frequency_rows(s, peaks, refined),
        "steps": step_rows,
    }
    return row, tables


def _report(rows: list[dict], tables: dict[str, list[dict]], cfg: _Settings) -> StructureReport:
    """The :class:`StructureReport` of the per-signal rows and table rows."""
    return StructureReport(
        signals=pd.DataFrame(rows),
        **{
            name: pd.DataFrame(tables[name], columns=list(cols))
            for name, cols in _TABLE_COLUMNS.items()
        },
        settings=dataclasses.asdict(cfg),
    )


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------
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

    Per signal ``r`` (measured - simulated); the tests and the verdict rules are those of the
    module docstring (:mod:`scooter_drake.diagnosis.residual_structure`).

    Parameters
    ----------
    residual : pandas.DataFrame or pandas.Series
        Residual per signal (columns; ``time_s`` / ``t_rel_s`` are ignored; a Series is one
        signal, its name), e.g. :func:`~scooter_drake.diagnosis.residuals.residual_series`.
    time : array_like, optional
        Sample times [s], uniform; default ``residual["time_s"]``.
    phases : array_like, optional
        Phase label of every sample (:func:`~scooter_drake.diagnosis.phases.phase_labels`);
        no phase table without it.
    features : pandas.DataFrame, optional
        Feature library on the same rows
        (:func:`~scooter_drake.diagnosis.features.correlation_features`).
    noise_sd : dict, optional
        Signal -> expected sensor noise (ChannelNoise or sd [signal unit]);
        :func:`~scooter_drake.diagnosis.sensor_level.sensor_noise` gives the rig's defaults.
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
    res, signals, t = _residual_columns(residual, time)
    fs = _sampling_rate(t, len(res), lags, fs, alpha)
    cfg = _Settings(alpha, lags, fs, segment_s, min_power_share, sd_tolerance, max_terms)
    noise_sd = dict(noise_sd or {})
    ph = _phase_array(phases, len(t))
    feat = _feature_arrays(features, len(t))
    rows, tables = [], {name: [] for name in _TABLE_COLUMNS}
    for s in signals:
        r = finite_array(res[s], f"residual {s}")
        row, parts = _analyse_signal(s, r, t, ph, feat, noise_sd.get(s), cfg)
        rows.append(row)
        for name, part in parts.items():
            tables[name].extend(part)
    return _report(rows, tables, cfg)
