"""Residuals of a measured run against the model's simulation, and what structure they hold.

Pure numpy / scipy / pandas (no Drake). Three steps, each usable on its own:

1. :func:`residual_series` (here) - measured minus simulated for each signal, the simulation
   linearly interpolated onto the measured time base after aligning both runs on their own
   braking onset ``t_b`` (time ``t - t_b`` [s]), over the whole overlap of the two records (not
   only the tuning window of :mod:`scooter_drake.evaluation.cost`). :func:`aligned_simulation`
   gives the model's states and inputs on the same rows, for the phase labels and the feature
   library.
2. :func:`~scooter_drake.diagnosis.phases.phase_labels` - the maneuver phase of every sample
   (standstill, acceleration, cruise, braking onset, braking, lock, stop; thresholds in
   :class:`~scooter_drake.diagnosis.phases.PhaseThresholds`).
3. :func:`~scooter_drake.diagnosis.residual_structure.residual_structure` - per signal: bias,
   drift, dominant frequencies, energy per phase, whiteness (Ljung-Box) and the RMS against the
   sensor's noise, correlation with a feature library
   (:func:`~scooter_drake.diagnosis.features.correlation_features`), and a verdict ``"white
   noise at the sensor level"`` or ``"structured: <reasons>"``.

:func:`residual_report` (here) chains the three for a run (``.data``, ``.t_brake_s``) and its
simulation, with the rig's default sensor noise
(:func:`~scooter_drake.diagnosis.sensor_level.sensor_noise`).

Body signals (``gyro_*``) of a measured run must be aligned to the vehicle clock first
(:func:`scooter_drake.runs.processing.align_body_to_vehicle`). The whiteness test expects the
*unfiltered* measured signals: a zero-phase low-pass (the paper's 20 Hz filter) colours the
sensor noise, and the Ljung-Box test then rightly calls the residual autocorrelated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ._signals import (
    T_REL,
    TIME,
    finite_array,
    finite_scalar,
    require_columns,
    run_frame,
    time_base,
)
from .features import correlation_features
from .phases import phase_labels
from .residual_structure import residual_structure
from .sensor_level import sensor_noise

__all__ = [
    "aligned_simulation",
    "residual_report",
    "residual_series",
]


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
    require_columns(measured, [TIME], "measured")
    require_columns(simulated, [TIME], "simulated")
    t_b_meas = finite_scalar(t_b_meas, "t_b_meas")
    t_b_sim = finite_scalar(t_b_sim, "t_b_sim")
    t_meas = time_base(measured[TIME], "measured time_s")
    t_sim = time_base(simulated[TIME], "simulated time_s")
    if columns is None:
        columns = [
            c
            for c in simulated.columns
            if c != TIME and pd.api.types.is_numeric_dtype(simulated[c])
        ]
    require_columns(simulated, columns, "simulated")
    rel_meas = t_meas - t_b_meas
    rel_sim = t_sim - t_b_sim
    keep = _overlap_rows(rel_meas, rel_sim)
    out = {TIME: t_meas[keep], T_REL: rel_meas[keep]}
    for name in columns:
        x = finite_array(simulated[name], f"simulated {name}")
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
    require_columns(measured, [TIME], "measured")
    require_columns(simulated, [TIME], "simulated")
    if signals is None:
        signals = [c for c in measured.columns if c != TIME and c in simulated.columns]
        if not signals:
            raise ValueError("measured and simulated have no signal column in common")
    signals = list(signals)
    if not signals:
        raise ValueError("signals is empty")
    require_columns(measured, signals, "measured")
    require_columns(simulated, signals, "simulated")
    sim = aligned_simulation(measured, simulated, t_b_meas, t_b_sim, columns=signals)
    t_meas = measured[TIME].to_numpy(dtype=np.float64)
    keep = np.isin(t_meas, sim[TIME].to_numpy())
    out = {TIME: sim[TIME].to_numpy(), T_REL: sim[T_REL].to_numpy()}
    for name in signals:
        m = finite_array(measured[name], f"measured {name}")[keep]
        out[name] = m - sim[name].to_numpy()
    frame = pd.DataFrame(out)
    frame.attrs.update(t_b_s=float(t_b_meas), t_b_sim_s=float(t_b_sim), signals=signals)
    return frame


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
        Also return the full
        :class:`~scooter_drake.diagnosis.structure_report.StructureReport`.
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
    data, t_b = run_frame(run)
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
