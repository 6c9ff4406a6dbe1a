"""Sparse regressions of one run's residuals on the simulation's feature library.

* the regression targets: :func:`longitudinal_force_residual` (``m (a_x,meas - a_x,sim)``
  [N]) and :func:`wheel_force_residual` (``m r d(omega_res)/dt`` [N]);
* :func:`describe_residuals` - one :class:`~scooter_drake.diagnosis.sindy.SparseResidualModel`
  per residual target of a run (the longitudinal residual and every gyro residual [rad/s]),
  described in one sentence each.

Pure numpy / scipy / pandas (no Drake).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pandas as pd

from ._signals import TIME, finite_array, require_columns, run_frame, smoothed_derivative, time_base
from .features import feature_library
from .residuals import aligned_simulation, residual_series
from .sindy import SparseResidualModel, describe

__all__ = ["describe_residuals", "longitudinal_force_residual", "wheel_force_residual"]


def longitudinal_force_residual(
    residual: pd.DataFrame | pd.Series, total_mass_kg: float, column: str = "ax_deck_mps2"
) -> pd.Series:
    """Longitudinal residual force ``m (a_x,meas - a_x,sim)`` [N].

    Parameters
    ----------
    residual : pandas.DataFrame or pandas.Series
        Deck acceleration residual [m/s^2] (a Series, or a frame with ``column``, e.g.
        :func:`~scooter_drake.diagnosis.residuals.residual_series`).
    total_mass_kg : float
        Scooter + rider mass [kg].
    column : str
        Column of the acceleration residual in a DataFrame.

    Returns
    -------
    pandas.Series
        ``F_res_N`` [N], same index.

    Raises
    ------
    ValueError
        Missing column, NaN, non-positive mass.
    """
    m = float(total_mass_kg)
    if not (math.isfinite(m) and m > 0):
        raise ValueError(f"total_mass_kg must be > 0, got {total_mass_kg!r}")
    if isinstance(residual, pd.DataFrame):
        require_columns(residual, [column], "residual")
        residual = residual[column]
    a = finite_array(residual, "acceleration residual")
    return pd.Series(m * a, index=residual.index, name="F_res_N")


def wheel_force_residual(
    residual: pd.DataFrame,
    total_mass_kg: float,
    wheel_radius_m: float,
    column: str = "omega_front_radps",
    smoothing_s: float = 0.1,
) -> pd.Series:
    """Longitudinal residual force from a wheel-speed residual: ``m r d(omega_res)/dt`` [N].

    Valid while the wheel rolls (no lock: use the front wheel, or mask the lock phase). The
    derivative is a quadratic Savitzky-Golay one over ``smoothing_s``.

    Parameters
    ----------
    residual : pandas.DataFrame
        ``time_s`` [s] and the wheel-speed residual ``column`` [rad/s].
    total_mass_kg : float
        Scooter + rider mass [kg].
    wheel_radius_m : float
        Rolling radius [m].
    column : str
        Wheel-speed residual column.
    smoothing_s : float
        Derivative window [s].

    Returns
    -------
    pandas.Series
        ``F_res_N`` [N].

    Raises
    ------
    ValueError
        Missing columns, NaN, non-positive mass or radius.
    """
    for name, val in (("total_mass_kg", total_mass_kg), ("wheel_radius_m", wheel_radius_m)):
        if not (math.isfinite(float(val)) and float(val) > 0):
            raise ValueError(f"{name} must be > 0, got {val!r}")
    require_columns(residual, [TIME, column], "residual")
    t = time_base(residual[TIME], "time_s")
    w = finite_array(residual[column], column)
    dw = smoothed_derivative(t, w, smoothing_s)
    return pd.Series(
        float(total_mass_kg) * float(wheel_radius_m) * dw, index=residual.index, name="F_res_N"
    )


def describe_residuals(
    run,
    simulated: pd.DataFrame,
    t_b_sim: float,
    *,
    total_mass_kg: float | None = None,
    signals: Sequence[str] | None = None,
    **model_kwargs,
) -> pd.DataFrame:
    """Sparse models of a run's residuals on the simulation's library (one row per target).

    Targets: the longitudinal residual (``m * (a_x,meas - a_x,sim)`` [N] with
    ``total_mass_kg``, else the acceleration residual [m/s^2]) and every gyro residual
    [rad/s] present in both frames (or those in ``signals``). Each is fitted by
    :class:`SparseResidualModel` on :func:`feature_library` of the aligned simulation over the
    whole overlap of the records.

    Parameters
    ----------
    run : PreparedRun-like or tuple
        ``.data`` and ``.t_brake_s`` [s], or a ``(frame, t_b)`` tuple.
    simulated : pandas.DataFrame
        Simulation of the same maneuver.
    t_b_sim : float
        Braking onset of the simulation [s].
    total_mass_kg : float, optional
        Scooter + rider mass [kg] for the force target.
    signals : sequence of str, optional
        Residual signals to model; default ``ax_deck_mps2`` and the ``gyro_*`` columns.
    **model_kwargs
        Passed to :class:`SparseResidualModel` (default ``n_bootstrap=30``).

    Returns
    -------
    pandas.DataFrame
        ``target``, ``unit``, ``description``
        (:func:`~scooter_drake.diagnosis.sindy.describe`), ``r2``, ``terms``, ``stable_terms``,
        ``threshold``.

    Raises
    ------
    ValueError
        No target signal in both frames, or the checks of the underlying functions.
    """
    data, t_b = run_frame(run)
    if signals is None:
        signals = [
            c
            for c in data.columns
            if (c == "ax_deck_mps2" or c.startswith("gyro_")) and c in simulated.columns
        ]
    else:
        signals = [c for c in signals if c in data.columns and c in simulated.columns]
    if not signals:
        raise ValueError("no residual target (ax_deck_mps2 or gyro_*) in both frames")
    res = residual_series(data, simulated, signals, t_b, t_b_sim)
    sim = aligned_simulation(data, simulated, t_b, t_b_sim)
    library = feature_library(sim)
    model_kwargs.setdefault("n_bootstrap", 30)
    rows = []
    for s in signals:
        if s == "ax_deck_mps2" and total_mass_kg is not None:
            y, name, unit = longitudinal_force_residual(res, total_mass_kg), "F_res", "N"
        elif s == "ax_deck_mps2":
            y, name, unit = res[s], "a_x residual", "m/s^2"
        else:
            y, name, unit = res[s], f"{s} residual", "rad/s"
        model = SparseResidualModel(**model_kwargs).fit(library, y)
        rows.append(
            {
                "target": name,
                "unit": unit,
                "description": describe(model, name, unit),
                "r2": model.score_,
                "terms": ", ".join(model.active_features_),
                "stable_terms": ", ".join(model.stable_features_),
                "threshold": model.threshold_,
            }
        )
    return pd.DataFrame(rows)
