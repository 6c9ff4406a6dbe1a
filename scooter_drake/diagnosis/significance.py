"""Significance tests on residual series, with autocorrelated samples in mind.

* :func:`autocorrelation`, :func:`effective_sample_size` (Bretherton et al. 1999) and the
  Ljung-Box whiteness test :func:`ljung_box`;
* :func:`pearson_p_value` - p-value of a correlation with an effective sample size;
* :func:`psd_peaks` - the Welch PSD peaks above the noise floor (chi^2 test per bin) and
  :func:`refine_frequency`, :func:`format_frequency` for their frequency [Hz];
* :func:`stepwise_decomposition` - greedy forward selection of the terms (bias, drift,
  sinusoids, features) explaining a residual's sum of squares, by partial F-tests.

Used by :func:`~scooter_drake.diagnosis.residual_structure.residual_structure`. Pure numpy /
scipy (no Drake).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal as sps
from scipy import stats

__all__ = [
    "autocorrelation",
    "effective_sample_size",
    "format_frequency",
    "ljung_box",
    "pearson_p_value",
    "psd_peaks",
    "refine_frequency",
    "stepwise_decomposition",
]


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


def pearson_p_value(r: float, n_eff: float) -> float:
    """Two-sided p-value of a Pearson r with ``n_eff`` independent samples (t-test)."""
    dof = n_eff - 2
    if dof <= 0:
        return 1.0
    if abs(r) >= 1:
        return 0.0
    tt = r * math.sqrt(dof / (1 - r * r))
    return float(2 * stats.t.sf(abs(tt), dof))


def format_frequency(f: float, df: float) -> str:
    """``f`` [Hz] rounded to the decimals the resolution ``df`` [Hz] supports."""
    digits = max(0, -int(math.floor(math.log10(df)))) if df < 1 else 0
    return f"{round(f, digits):g}"


def psd_peaks(x, fs, segment_s, noise_sd, alpha, min_power_share):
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


def refine_frequency(t: np.ndarray, x: np.ndarray, f0: float, df: float) -> float:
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


def stepwise_decomposition(r, candidates, alpha, max_terms):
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
