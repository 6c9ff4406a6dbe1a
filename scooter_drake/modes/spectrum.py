"""The dominant frequency of a measured or simulated signal, e.g. the deck a_x during braking,
to set beside the linearised modes of :mod:`scooter_drake.modes`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from scooter_drake.schema import TIME

__all__ = ["dominant_frequency", "braking_ax_frequency"]


def dominant_frequency(
    signal,
    fs: float,
    *,
    f_min: float = 1.0,
    f_max: float | None = None,
    pad: int = 16,
) -> float:
    """Frequency [Hz] of the largest spectral peak of ``signal`` sampled at ``fs`` [Hz].

    The signal is linearly detrended and Hann-windowed, then its FFT zero-padded ``pad`` times
    (a record T long resolves about 1/T; the padding and a parabolic fit of the log-magnitude
    around the peak bin locate the peak to a fraction of that). Only ``[f_min, f_max]`` is
    searched (default up to Nyquist).
    """
    from scipy.signal import detrend

    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or x.size < 8:
        raise ValueError(f"signal must be 1-D with at least 8 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or inf")
    if not fs > 0.0:
        raise ValueError(f"fs = {fs}: must be > 0")
    x = detrend(x) * np.hanning(x.size)
    n = pad * x.size
    spectrum = np.abs(np.fft.rfft(x, n))
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    f_max = 0.5 * fs if f_max is None else f_max
    band = np.flatnonzero((freqs >= f_min) & (freqs <= f_max))
    if band.size < 3:
        raise ValueError(f"band [{f_min}, {f_max}] Hz holds fewer than 3 frequency bins")
    k = int(band[np.argmax(spectrum[band])])
    if 0 < k < spectrum.size - 1:
        a, b, c = np.log(spectrum[k - 1 : k + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom != 0 else 0.0
        return float(freqs[k] + shift * (freqs[1] - freqs[0]))
    return float(freqs[k])


def braking_ax_frequency(
    frame: pd.DataFrame,
    t_brake_s: float | None = None,
    *,
    window_s: tuple[float, float] = (0.3, 2.0),
    column: str = "ax_deck_mps2",
    **kwargs,
) -> float:
    """:func:`dominant_frequency` of ``column`` over ``[t_b + window_s[0], t_b + window_s[1]]``."""
    t_b = frame.attrs.get("t_brake_s") if t_brake_s is None else t_brake_s
    if t_b is None:
        raise ValueError("braking instant unknown: pass t_brake_s")
    t = frame[TIME].to_numpy()
    keep = (t >= t_b + window_s[0]) & (t <= t_b + window_s[1])
    if keep.sum() < 8:
        raise ValueError(f"window {window_s} s after t_b = {t_b} s holds fewer than 8 samples")
    fs = 1.0 / float(np.median(np.diff(t[keep])))
    return dominant_frequency(frame[column].to_numpy()[keep], fs, **kwargs)
