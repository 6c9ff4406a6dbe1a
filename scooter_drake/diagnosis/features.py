"""Feature libraries built from the simulated states and inputs, on the residual's rows.

* :func:`correlation_features` - the library that
  :func:`~scooter_drake.diagnosis.residual_structure.residual_structure` correlates each
  residual with (speed [m/s], slips [-], wheel loads and forces [N], brake [-] and its
  delayed copies, pitch [rad] and pitch rate [rad/s], throttle [-], rider joints);
* :func:`feature_library` - the candidate terms ``Theta(x)`` of the sparse regressions
  (:class:`~scooter_drake.diagnosis.sindy.SparseResidualModel`) and of the best-subset laws
  (:mod:`scooter_drake.diagnosis.laws`), each with its unit in ``attrs["units"]``;
* :func:`coef_unit` - the unit of a term's coefficient (target unit per term unit).

Pure numpy / scipy / pandas (no Drake).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ._signals import (
    TIME,
    delayed,
    finite_array,
    finite_scalar,
    require_columns,
    smoothed_derivative,
    time_base,
)

__all__ = [
    "DEFAULT_BRAKE_DELAYS_S",
    "DEFAULT_LIBRARY_DELAYS_S",
    "coef_unit",
    "correlation_features",
    "feature_library",
]

#: Delays of the brake command in the correlation library [s] (10, 20, 50, 100 ms).
DEFAULT_BRAKE_DELAYS_S: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1)
#: Brake delays of :func:`feature_library` [s].
DEFAULT_LIBRARY_DELAYS_S: tuple[float, ...] = (0.05,)

# Columns of the simulation that are never features (time, positions, measured signals).
_NON_FEATURES = re.compile(r"^(time_s|t_rel_s|x_deck_m|z_deck_m|ax_deck_mps2|gyro_.*|omega_.*)$")
# Rider joint angles / rates when the simulation logs them (q_<joint>, qd_<joint>, v_<joint>,
# <joint>_rad, <joint>_radps other than deck pitch, gyros and wheel speeds).
_JOINT = re.compile(r"^(q_|qd_|v_).+|.+_rad$|.+_radps$")


def correlation_features(
    frame: pd.DataFrame,
    brake_delays_s: Sequence[float] = DEFAULT_BRAKE_DELAYS_S,
    joints: bool = True,
) -> pd.DataFrame:
    """Feature library for :func:`~scooter_drake.diagnosis.residual_structure.residual_structure`
    from the model's states and inputs.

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
        Simulation on the residual's time base
        (:func:`~scooter_drake.diagnosis.residuals.aligned_simulation`), with ``time_s``.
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
    require_columns(frame, [TIME], "frame")
    t = time_base(frame[TIME], "time_s")
    out: dict[str, np.ndarray] = {}

    def col(name):
        return finite_array(frame[name], name)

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
            d = finite_scalar(d, "brake delay")
            if d < 0:
                raise ValueError(f"brake delays must be >= 0 s, got {d}")
            out[f"brake(t-{d * 1000:g}ms)"] = delayed(t, b, d)
    if "throttle" in frame.columns:
        out["throttle"] = col("throttle")
    if "pitch_deck_rad" in frame.columns:
        p = col("pitch_deck_rad")
        out["pitch_deck"] = p
        out["pitch_rate"] = smoothed_derivative(t, p, 0.05)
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


def _library_terms(sim: pd.DataFrame, delays: Sequence[float]) -> dict[str, tuple]:
    """name -> (source columns, unit, builder(t) -> array)."""
    c = {name: sim[name] for name in sim.columns}

    def arr(name):
        return finite_array(c[name], name)

    terms: dict[str, tuple] = {"1": ((), "1", lambda t: np.ones(len(t)))}
    terms["v"] = (("speed_mps",), "m/s", lambda t: arr("speed_mps"))
    terms["v^2"] = (("speed_mps",), "(m/s)^2", lambda t: arr("speed_mps") ** 2)
    terms["v|v|"] = (("speed_mps",), "(m/s)^2", lambda t: arr("speed_mps") * abs(arr("speed_mps")))
    for w in ("front", "rear"):
        terms[f"slip_{w}"] = ((f"slip_{w}",), "1", lambda t, w=w: arr(f"slip_{w}"))
    for w in ("front", "rear"):
        terms[f"Fz_{w}"] = ((f"fz_{w}_N",), "N", lambda t, w=w: arr(f"fz_{w}_N"))
    for w in ("front", "rear"):
        terms[f"Fx_{w}"] = ((f"fx_{w}_N",), "N", lambda t, w=w: arr(f"fx_{w}_N"))
    terms["brake"] = (("brake",), "1", lambda t: arr("brake"))
    for d in delays:
        terms[f"brake(t-{d * 1000:g}ms)"] = (
            ("brake",),
            "1",
            lambda t, d=d: delayed(t, arr("brake"), d),
        )
    terms["dbrake/dt"] = (("brake",), "1/s", lambda t: np.gradient(arr("brake"), t))
    terms["pitch"] = (("pitch_deck_rad",), "rad", lambda t: arr("pitch_deck_rad"))
    terms["pitch_rate"] = (
        ("pitch_deck_rad",),
        "rad/s",
        lambda t: smoothed_derivative(t, arr("pitch_deck_rad"), 0.05),
    )
    # products where meaningful: linear tyre force (slip x load), speed-dependent brake friction
    for w in ("front", "rear"):
        terms[f"slip_{w}*Fz_{w}"] = (
            (f"slip_{w}", f"fz_{w}_N"),
            "N",
            lambda t, w=w: arr(f"slip_{w}") * arr(f"fz_{w}_N"),
        )
    # lever-gated speed forms (act only while the lever is pulled: brake = S_b, 0 before it)
    terms["brake*v"] = (("brake", "speed_mps"), "m/s", lambda t: arr("brake") * arr("speed_mps"))
    terms["brake*v^2"] = (
        ("brake", "speed_mps"),
        "(m/s)^2",
        lambda t: arr("brake") * arr("speed_mps") ** 2,
    )
    return terms


def feature_library(
    simulated: pd.DataFrame,
    columns: Sequence[str] | None = None,
    brake_delays_s: Sequence[float] = DEFAULT_LIBRARY_DELAYS_S,
) -> pd.DataFrame:
    """Candidate terms for :class:`~scooter_drake.diagnosis.sindy.SparseResidualModel` from the
    simulated states and inputs.

    Terms (name [unit] <- source columns):

    ``1`` [1]; ``v`` [m/s], ``v^2`` [(m/s)^2], ``v|v|`` [(m/s)^2] (sign-preserving drag form)
    <- ``speed_mps``; ``slip_front``, ``slip_rear`` [1]; ``Fz_front``, ``Fz_rear`` [N]
    <- ``fz_*_N``; ``Fx_front``, ``Fx_rear`` [N] <- ``fx_*_N``; ``brake`` [1],
    ``brake(t-50ms)`` [1] (one per ``brake_delays_s``: ``brake(t - d)``, held at the first value
    before the record), ``dbrake/dt`` [1/s] (central differences); ``pitch`` [rad],
    ``pitch_rate`` [rad/s] (Savitzky-Golay, 50 ms) <- ``pitch_deck_rad``; products
    ``slip_front*Fz_front``, ``slip_rear*Fz_rear`` [N] (linear tyre force ~ C slip Fz),
    ``brake*v`` [m/s] and ``brake*v^2`` [(m/s)^2] <- ``brake``, ``speed_mps`` (lever-gated
    forms: a speed-dependent brake friction, a foot dragged while braking; zero while the lever
    is released).

    Parameters
    ----------
    simulated : pandas.DataFrame
        The simulation on the target's time base (e.g.
        :func:`~scooter_drake.diagnosis.residuals.aligned_simulation`), with ``time_s`` [s].
    columns : sequence of str, optional
        Term names to build; default every term whose source columns exist.
    brake_delays_s : sequence of float
        Delays of the brake copies [s].

    Returns
    -------
    pandas.DataFrame
        One column per term, same index; ``attrs["units"]`` maps term -> unit.

    Raises
    ------
    ValueError
        No ``time_s``, unknown term, a requested term's source column missing, NaN values,
        negative delay.
    """
    require_columns(simulated, [TIME], "simulated")
    t = time_base(simulated[TIME], "simulated time_s")
    delays = []
    for d in brake_delays_s:
        d = float(d)
        if not (math.isfinite(d) and d >= 0):
            raise ValueError(f"brake delays must be finite and >= 0 s, got {d}")
        delays.append(d)
    terms = _library_terms(simulated, delays)
    if columns is None:
        names = [k for k, (src, _, _) in terms.items() if all(s in simulated.columns for s in src)]
    else:
        names = list(columns)
        unknown = [k for k in names if k not in terms]
        if unknown:
            raise ValueError(f"unknown library term(s) {unknown}; known: {list(terms)}")
        for k in names:
            missing = [s for s in terms[k][0] if s not in simulated.columns]
            if missing:
                raise ValueError(f"term {k!r} needs simulated column(s) {missing}")
    frame = pd.DataFrame({k: terms[k][2](t) for k in names}, index=simulated.index)
    frame.attrs["units"] = {k: terms[k][1] for k in names}
    return frame


def coef_unit(target_unit: str, feature_unit: str) -> str:
    """Unit of a coefficient: ``target_unit`` for a dimensionless term, else ``"<target> per
    <feature>"`` (e.g. ``"N per (m/s)^2"``)."""
    if feature_unit in ("", "1"):
        return target_unit
    return f"{target_unit} per {feature_unit}"
