"""Input checks and signal primitives shared by the residual analysis and the sparse regressions.

Package-internal (the module name is private, its names are public within
:mod:`scooter_drake.diagnosis`): DataFrame column checks, finite arrays, scalars and strictly
increasing time bases [s], the Savitzky-Golay derivative, the delayed copy ``x(t - d)`` of a
signal and the ``(data, t_b)`` of a run. Pure numpy / scipy / pandas (no Drake).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import signal as sps

from scooter_drake.schema import TIME

__all__ = [
    "TIME",
    "T_REL",
    "delayed",
    "finite_array",
    "finite_scalar",
    "require_columns",
    "run_frame",
    "smoothed_derivative",
    "time_base",
]

T_REL = "t_rel_s"
"""Time relative to the braking onset ``t - t_b`` [s] (column of the aligned frames)."""


def require_columns(frame: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    """Raise ValueError unless ``frame`` is a DataFrame holding every one of ``columns``."""
    if not isinstance(frame, pd.DataFrame):
        raise ValueError(f"{what} must be a pandas DataFrame, got {type(frame).__name__}")
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what} lacks column(s) {missing}; it has {list(frame.columns)}")


def finite_array(values, name: str) -> np.ndarray:
    """``values`` as a float64 array; ValueError when not numeric or holding NaN/inf."""
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be numeric: {err}") from err
    bad = ~np.isfinite(x)
    if bad.any():
        first = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(f"{name} has {int(bad.sum())} NaN/inf value(s) (first at row {first})")
    return x


def time_base(values, name: str) -> np.ndarray:
    """A 1-D, strictly increasing, finite time base [s] with at least 2 samples."""
    t = finite_array(values, name)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"{name} must be a 1-D time base with >= 2 samples")
    if not np.all(np.diff(t) > 0):
        raise ValueError(f"{name} must be strictly increasing")
    return t


def finite_scalar(value, name: str) -> float:
    """``value`` as a finite float; ValueError otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a number, got {value!r}") from err
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def smoothed_derivative(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """``dx/dt`` by a quadratic Savitzky-Golay filter over ``window_s`` [s].

    Central differences (``numpy.gradient``) when the window holds fewer than 5 samples.
    """
    dt = float(np.median(np.diff(t)))
    n = len(x)
    w = int(round(window_s / dt)) | 1  # odd
    w = min(w, n if n % 2 else n - 1)
    if w >= 5:
        return sps.savgol_filter(x, w, 2, deriv=1, delta=dt, mode="interp")
    return np.gradient(x, t)


def delayed(t: np.ndarray, x: np.ndarray, delay_s: float) -> np.ndarray:
    """``x(t - delay)`` [unit of x], held at ``x[0]`` before the record."""
    return np.interp(t - delay_s, t, x, left=x[0], right=x[-1])


def run_frame(run) -> tuple[pd.DataFrame, float]:
    """(data, t_b) of a PreparedRun-like object (``.data``, ``.t_brake_s``) or a (frame, t_b)."""
    if isinstance(run, tuple) and len(run) == 2:
        return run[0], finite_scalar(run[1], "t_b")
    data = getattr(run, "data", None)
    t_b = getattr(run, "t_brake_s", None)
    if not isinstance(data, pd.DataFrame) or t_b is None:
        raise ValueError("run must have .data (DataFrame) and .t_brake_s, or be (frame, t_b)")
    return data, finite_scalar(t_b, "run.t_brake_s")
