"""Validation of run columns and time series against the run format.

Every check raises :class:`~scooter_drake.runs.format.RunFormatError` naming the file, the
field (column), the offending value and, for per-sample problems, the row and its time.
The checks run in a fixed order so that one defect yields one predictable message:
columns -> cell parsing -> finiteness -> time base -> sampling rate -> physical limits ->
metadata cross-checks.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .format import (
    MIN_SAMPLES,
    PHYSICAL_LIMITS,
    SIGNALS,
    TIME,
    RunFormatError,
    RunMetadata,
    is_custom_column,
    suggest_column,
)

__all__ = [
    "GAP_FACTOR",
    "JITTER_TOL",
    "RATE_TOL",
    "check_columns",
    "check_metadata_against_data",
    "check_physical_limits",
    "check_time_base",
    "parse_numeric",
    "validate_frame",
]

GAP_FACTOR = 1.5
"""A time step longer than this many median periods is a gap."""
JITTER_TOL = 0.01
"""Largest accepted deviation of a time step from the median period (fraction of it)."""
RATE_TOL = 0.01
"""Largest accepted relative difference between measured and declared sampling rate."""

_NUMBER_RE = re.compile(
    r"\s*[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)\s*", re.IGNORECASE
)


def check_columns(names: Sequence[Any], file: str | Path | None) -> list[str]:
    """Check column names: known SI names, ``x_`` custom names, no duplicates, ``time_s``.

    Parameters
    ----------
    names : sequence
        Column names in file order.
    file : str or Path, optional
        File for error messages.

    Returns
    -------
    list of str
        The names, unchanged.

    Raises
    ------
    RunFormatError
        Empty, non-string, unknown, wrong-unit or duplicated names; no ``time_s``; no signal.
    """
    names = list(names)
    seen: set[str] = set()
    for name in names:
        if not isinstance(name, str) or not name.strip():
            raise RunFormatError(file, "columns", name, "empty or non-string column name")
        if name in seen:
            raise RunFormatError(file, name, name, "duplicated column")
        seen.add(name)
        if name == TIME or name in SIGNALS or is_custom_column(name):
            continue
        hint = suggest_column(name)
        if hint is not None and hint != name:
            msg = f"unknown column (unit-less or wrong unit?); expected SI column '{hint}'"
        else:
            msg = "unknown column; use a known SI signal name or prefix custom columns with 'x_'"
        raise RunFormatError(file, name, name, msg)
    if TIME not in seen:
        raise RunFormatError(file, TIME, None, "missing required time column 'time_s' [s]")
    if not any(n in SIGNALS for n in names):
        raise RunFormatError(file, "columns", names, "no signal column at all")
    return names


def parse_numeric(
    values: np.ndarray | pd.Series,
    column: str,
    file: str | Path | None,
    time: np.ndarray | None = None,
) -> np.ndarray:
    """Parse a column of text cells into float64, exactly (Python ``float`` round trip).

    Parameters
    ----------
    values : array-like of str
        Cell texts of one column.
    column : str
        Column name, for error messages.
    file : str or Path, optional
        File for error messages.
    time : numpy.ndarray, optional
        Parsed ``time_s`` [s], to report the time of a bad row.

    Returns
    -------
    numpy.ndarray
        float64 values (may still contain NaN/inf; see :func:`validate_frame`).

    Raises
    ------
    RunFormatError
        Missing (empty) or non-numeric cell, naming the first such row.
    """
    cells = pd.Series(np.asarray(values, dtype=object)).fillna("").astype(str)
    ok = cells.str.fullmatch(_NUMBER_RE.pattern, case=False).to_numpy(dtype=bool)
    if not ok.all():
        row = int(np.argmin(ok))
        text = cells.iloc[row]
        what = "missing value (empty cell)" if not text.strip() else "non-numeric value"
        t = None
        if time is not None and row < len(time) and np.isfinite(time[row]):
            t = float(time[row])
        raise RunFormatError(file, column, text, what, row=row, time=t)
    return np.fromiter((float(c) for c in cells), dtype=np.float64, count=len(cells))


def _first_bad(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def check_finite(df: pd.DataFrame, file: str | Path | None) -> None:
    """Reject NaN and infinite values, naming the first bad row of the first bad column.

    Parameters
    ----------
    df : pandas.DataFrame
        float64 columns.
    file : str or Path, optional

    Raises
    ------
    RunFormatError
    """
    time = df[TIME].to_numpy() if TIME in df.columns else None
    for col in df.columns:
        x = df[col].to_numpy(dtype=np.float64)
        bad = ~np.isfinite(x)
        if bad.any():
            row = _first_bad(bad)
            t = None
            if time is not None and col != TIME and np.isfinite(time[row]):
                t = float(time[row])
            kind = "NaN value" if np.isnan(x[row]) else "infinite value"
            raise RunFormatError(file, col, float(x[row]), kind, row=row, time=t)


def check_time_base(
    t: np.ndarray, sampling_rate_hz: float | None, file: str | Path | None
) -> float:
    """Check the time base: enough samples, increasing, no duplicates, no gaps, uniform.

    Parameters
    ----------
    t : numpy.ndarray
        ``time_s`` values [s], finite.
    sampling_rate_hz : float, optional
        Declared sampling rate [Hz]; when given, the measured rate must agree within
        :data:`RATE_TOL`.
    file : str or Path, optional

    Returns
    -------
    float
        Measured sampling rate ``(n - 1) / (t[-1] - t[0])`` [Hz].

    Raises
    ------
    RunFormatError
    """
    n = len(t)
    if n < MIN_SAMPLES:
        raise RunFormatError(file, TIME, n, f"too few samples (need at least {MIN_SAMPLES})")
    dt = np.diff(t)
    if (dt < 0).any():
        row = _first_bad(dt < 0) + 1
        msg = f"time not increasing (previous sample at {float(t[row - 1])!r} s)"
        raise RunFormatError(file, TIME, float(t[row]), msg, row=row, time=float(t[row]))
    if (dt == 0).any():
        row = _first_bad(dt == 0) + 1
        msg = "duplicated timestamp"
        raise RunFormatError(file, TIME, float(t[row]), msg, row=row, time=float(t[row]))
    period = float(np.median(dt))
    if (dt > GAP_FACTOR * period).any():
        row = _first_bad(dt > GAP_FACTOR * period) + 1
        msg = f"gap of {dt[row - 1]:.6g} s before this sample (period {period:.6g} s)"
        raise RunFormatError(file, TIME, float(t[row]), msg, row=row, time=float(t[row]))
    jitter = np.abs(dt - period) > JITTER_TOL * period
    if jitter.any():
        row = _first_bad(jitter) + 1
        msg = (
            f"non-uniform time base: step {dt[row - 1]:.6g} s deviates more than "
            f"{JITTER_TOL:.0%} from the period {period:.6g} s"
        )
        raise RunFormatError(file, TIME, float(t[row]), msg, row=row, time=float(t[row]))
    rate = (n - 1) / float(t[-1] - t[0])
    if sampling_rate_hz is not None and abs(rate - sampling_rate_hz) > RATE_TOL * sampling_rate_hz:
        msg = f"declared rate disagrees with the time base ({rate:.6g} Hz measured)"
        raise RunFormatError(file, "sampling_rate_hz", sampling_rate_hz, msg)
    return rate


def check_physical_limits(df: pd.DataFrame, file: str | Path | None) -> None:
    """Reject physically impossible values (see :data:`PHYSICAL_LIMITS`).

    Parameters
    ----------
    df : pandas.DataFrame
        Finite float64 columns with ``time_s``.
    file : str or Path, optional

    Raises
    ------
    RunFormatError
    """
    t = df[TIME].to_numpy()
    for col in df.columns:
        if col not in PHYSICAL_LIMITS:
            continue
        lo, hi = PHYSICAL_LIMITS[col]
        x = df[col].to_numpy()
        bad = (x < lo) | (x > hi)
        if bad.any():
            row = _first_bad(bad)
            msg = f"physically impossible value, expected within [{lo:g}, {hi:g}]"
            raise RunFormatError(file, col, float(x[row]), msg, row=row, time=float(t[row]))


def check_metadata_against_data(
    df: pd.DataFrame, meta: RunMetadata, file: str | Path | None
) -> None:
    """Cross-check sidecar and data: ``t_brake_s`` inside the record, ``filtered`` columns exist.

    Parameters
    ----------
    df : pandas.DataFrame
    meta : RunMetadata
    file : str or Path, optional
        The sidecar, for error messages.

    Raises
    ------
    RunFormatError
    """
    t = df[TIME].to_numpy()
    if meta.t_brake_s is not None and not t[0] <= meta.t_brake_s <= t[-1]:
        msg = f"braking onset outside the record [{t[0]:.6g}, {t[-1]:.6g}] s"
        raise RunFormatError(file, "t_brake_s", meta.t_brake_s, msg)
    for col in meta.filtered:
        if col not in df.columns:
            raise RunFormatError(file, "filtered", col, "names a column absent from the data")


def _column_to_float(
    s: pd.Series, col: str, file: str | Path | None, time: np.ndarray | None
) -> np.ndarray:
    if pd.api.types.is_bool_dtype(s.dtype) or pd.api.types.is_complex_dtype(s.dtype):
        raise RunFormatError(file, col, str(s.dtype), "expected a real-valued column")
    if pd.api.types.is_numeric_dtype(s.dtype):
        return s.to_numpy(dtype=np.float64, na_value=np.nan)
    return parse_numeric(s.to_numpy(dtype=object), col, file, time)


def validate_frame(
    df: pd.DataFrame,
    meta: RunMetadata | None,
    file: str | Path | None,
    sidecar: str | Path | None = None,
) -> pd.DataFrame:
    """Run every data check on a DataFrame and return it as float64 with a RangeIndex.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns as in the run format; numeric or text cells.
    meta : RunMetadata, optional
        When given, the sampling rate and the metadata cross-checks are applied.
    file : str or Path, optional
        Data file for error messages.
    sidecar : str or Path, optional
        Sidecar for metadata error messages (defaults to ``file``).

    Returns
    -------
    pandas.DataFrame
        A new float64 DataFrame (input not modified).

    Raises
    ------
    RunFormatError
    """
    check_columns(list(df.columns), file)
    out = {TIME: _column_to_float(df[TIME], TIME, file, None)}
    for col in df.columns:
        if col != TIME:
            out[col] = _column_to_float(df[col], col, file, out[TIME])
    clean = pd.DataFrame(out, columns=list(df.columns))
    check_finite(clean, file)
    rate = None if meta is None else meta.sampling_rate_hz
    try:
        check_time_base(clean[TIME].to_numpy(), rate, file)
    except RunFormatError as exc:
        if exc.field == "sampling_rate_hz" and sidecar is not None:
            raise RunFormatError(sidecar, exc.field, exc.value, exc.message) from None
        raise
    check_physical_limits(clean, file)
    if meta is not None:
        check_metadata_against_data(clean, meta, sidecar if sidecar is not None else file)
    return clean
