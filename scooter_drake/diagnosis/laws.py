"""Best-subset laws of a residual over the braking phase, all runs pooled.

:func:`best_subset_residual_law` is an exhaustive best-subset regression (not SINDy / STLSQ:
every subset of at most ``max_terms`` candidate terms is fitted by ordinary least squares and
scored; why not PySINDy's sequentially thresholded least squares: with the 8 terms below and
laws of at most 3, the exhaustive search is exact and costs a few hundred small least-squares
solves, while STLSQ's threshold is one more tuning parameter that would itself need the
cross-validation across runs done here, and its thresholding of correlated terms such as ``v``
and ``v^2`` is order-dependent), of one residual (measured - simulated, aligned at each run's
onset, times ``scale``: the total mass [kg] turns the a_x residual [m/s^2] into the
longitudinal residual force [N]).

* **window** - from ``start_s`` [s] after the onset (past the onset transient, whose residual
  is timing) to ``end_s`` [s] or until the simulated speed falls below ``min_speed_mps`` [m/s]
  (a scooter at rest has no speed law). Pooling the runs of every level spans speeds from the
  cruise to the stop and several brake levels, which separates ``1``, ``v`` and ``v^2`` where
  one short window of one run cannot, and ``v`` from the lever-gated ``brake*v``.
* **speed** - ``speed="simulated"`` evaluates the terms on the aligned simulation's states: a
  simulation error. The simulated trajectory drifts from the measured one (a missing retarding
  force makes the truth stop earlier), so late in a stop the terms are evaluated at the wrong
  speed, and a force -c v reads as -c' v^2. ``speed="measured"`` (the default of the force law,
  ``ax_deck_mps2``) evaluates the speed terms on the measured speed, an equation error: the
  mean of the measured front and rear wheel spin rates [rad/s] times the model's effective
  rolling radius ``v_sim / mean(omega_sim)`` [m], taken from the aligned simulation sample by
  sample (it carries the model's tyre deflection, and a lock where both wheels lock alike).
  The residual itself, ``a_meas - a_sim``, is still the model's acceleration at the *simulated*
  state, so the window is then restricted to samples where (i) both speeds are above
  ``min_speed_mps`` and differ by less than ``max_speed_mismatch`` (10 %) of the simulated
  one: there the two states are close, so the residual is the missing force at the measured
  state to first order, and samples where the measured and the simulated wheels disagree on a
  lock (the radius ratio then misreads the speed) drop out; and (ii) both simulated wheels
  roll, ``|slip| <= MAX_SLIP`` (0.15, past the tyre's force peak): a sliding tyre's force is
  friction-limited, mu Fz, and a missing force shifts the wheel loads, so there the residual is
  the missing force plus the sliding tyre's reaction to it (a rolling braked wheel transmits
  its brake torque whatever its load). A run whose wheel slides through most of its stop
  contributes only its rolling samples (fewer than 10: none). Runs without both wheel speeds
  keep the simulated speed and window.
* **selection** - each subset is scored by its leave-one-run-out prediction error (each run
  predicted by the law fitted on the others); the sparsest subset within one standard error
  of the best is selected (Breiman et al. 1984; terms that only absorb run-to-run differences
  do not predict a left-out run).
* **significance** - the law is reported significant when its
  ``BIC = N_eff ln(RSS / N) + k ln(N_eff)`` is more than :data:`LAW_BIC_THRESHOLD` below the
  empty model's, ``N_eff`` from the lag-1 autocorrelation of the full-library fit's residual
  (the noise, if the library holds the law).

The candidate terms are those of :func:`~scooter_drake.diagnosis.features.feature_library`
(:data:`FORCE_LAW_TERMS` for the force: ``1``, ``v``, ``v^2``, ``brake``, the linear tyre forces
``slip x Fz`` and the lever-gated ``brake*v``, ``brake*v^2``, which act only while the lever
is pulled; :data:`BODY_LAW_TERMS` for a gyro residual [rad/s]). ``brake`` is the lever command
S_b of the aligned simulation: the measured run's lever (its level from the metadata, onset
aligned). A force law in these terms can be put into the model and fitted in closed loop
(:mod:`scooter_drake.diagnosis.law_loop`).
Pure numpy / pandas (no Drake).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from itertools import combinations

import numpy as np
import pandas as pd

from .features import coef_unit, feature_library
from .residuals import aligned_simulation, residual_series

__all__ = [
    "BODY_LAW_TERMS",
    "FORCE_LAW_TERMS",
    "LAW_BIC_THRESHOLD",
    "MAX_SPEED_MISMATCH",
    "ResidualLaw",
    "best_subset_residual_law",
    "measured_speed",
]

#: Terms of :func:`best_subset_residual_law` for the longitudinal residual force [N].
FORCE_LAW_TERMS: tuple[str, ...] = (
    "1",
    "v",
    "v^2",
    "brake",
    "slip_front*Fz_front",
    "slip_rear*Fz_rear",
    "brake*v",
    "brake*v^2",
)
#: ... and for a body (gyro) residual [rad/s].
BODY_LAW_TERMS: tuple[str, ...] = ("1", "v", "v^2", "brake", "pitch", "pitch_rate")
#: A law is reported as significant when its BIC is this much below the empty model's.
LAW_BIC_THRESHOLD = 10.0
#: ``speed="measured"``: largest relative difference of measured and simulated speed [-].
MAX_SPEED_MISMATCH = 0.10
#: ``speed="measured"``: largest |slip| [-] of the simulated wheels (past the tyre's peak,
#: 0.11-0.15, the wheel slides and its force is friction-limited, mu Fz).
MAX_SLIP = 0.15
#: The measured wheel spin rates [rad/s] the measured speed is taken from.
WHEEL_SPEEDS = ("omega_front_radps", "omega_rear_radps")


@dataclasses.dataclass
class ResidualLaw:
    """The best-subset law a residual follows over the braking phase of a set of runs.

    ``coef`` maps each selected term to its coefficient in ``target unit per term unit``;
    ``subsets`` scores every subset tried (BIC with the effective sample size, leave-one-run-out
    prediction RMSE).
    """

    target: str
    unit: str
    terms: tuple
    coef: dict
    units: dict
    r2: float
    delta_bic: float  # selected law vs no term (negative: the law explains structure)
    loro_rmse: float  # leave-one-run-out prediction RMSE of the selected law [target unit]
    empty_rmse: float  # RMS of the residual itself [target unit]
    n: int
    n_runs: int
    window: str
    subsets: pd.DataFrame
    selection: str = ""
    speed: str = "simulated"  # the terms' speed: simulated | measured | mixed (some runs each)
    n_eff: float = math.nan  # effective samples of the pooled residual (its BIC's)
    # the pooled samples and the whole term library, kept for :meth:`fixed_force_gap`
    pool: object = dataclasses.field(default=None, repr=False, compare=False)
    library_terms: tuple = ()

    @property
    def significant(self) -> bool:
        return bool(self.terms) and self.delta_bic < -LAW_BIC_THRESHOLD

    def form_gap(self, terms: Sequence[str]) -> float:
        """BIC of the law made of exactly ``terms`` minus the selected law's BIC (inf when
        that subset was not tried): above :data:`LAW_BIC_THRESHOLD` the residual clearly
        does not have that form."""
        if not len(self.subsets):
            return math.inf
        wanted = set(terms)
        same = self.subsets["terms"].map(lambda text: set(text.split(" + ")) == wanted)
        if not same.any():
            return math.inf
        return float(self.subsets.loc[same, "delta_bic"].iloc[0]) - self.delta_bic

    def fixed_force_gap(self, coefficients: dict) -> float:
        """How much worse (delta BIC, the law's effective samples) the selected law fits the
        residual once a force of the library's terms with these fixed ``coefficients`` (term
        -> target unit per term unit) is added to the model, i.e. taken off the residual.

        Nothing is fitted to the force: it is an effect at the size fitted elsewhere (a drag
        area fitted on the record before the onset), tested against this phase's equation
        error. inf when the samples are not kept or a term is not in the library (no test).
        """
        if self.pool is None or not coefficients:
            return math.inf
        if any(t not in self.library_terms for t in coefficients):
            return math.inf
        pool, index = self.pool, self.library_terms.index
        force = pool.X[:, [index(t) for t in coefficients]] @ np.array(list(coefficients.values()))
        cols = [index(t) for t in self.terms]
        rss = float(np.sum(pool.fit(cols)[1] ** 2))
        shifted = _Pool(pool.y - force, pool.X, pool.bounds)
        rss_shifted = float(np.sum(shifted.fit(cols)[1] ** 2))
        return self.n_eff * math.log(max(rss_shifted, 1e-300) / max(rss, 1e-300))

    def describe(self) -> str:
        where = f"{self.window}, {self.n_runs} runs pooled, {self.n} samples"
        if not self.significant:
            return (
                f"{self.target}: no term explains the residual beyond its noise ({where}; "
                f"best law {' + '.join(self.terms) or 'none'} at delta BIC "
                f"{self.delta_bic:.1f} > -{LAW_BIC_THRESHOLD:g})"
            )
        parts = []
        for k, term in enumerate(self.terms):
            c = self.coef[term]
            sign = "-" if c < 0 else ("" if k == 0 else "+")
            unit = coef_unit(self.unit, self.units.get(term, "1"))
            body = f"{abs(c):.3g} [{unit}]" if term == "1" else f"{abs(c):.3g} * {term} [{unit}]"
            parts.append(f"{sign}{body}" if k == 0 else f"{sign} {body}")
        text = f"{self.target} behaves like " + " ".join(parts)
        text += (
            f" ({where}; delta BIC {self.delta_bic:.0f} vs no term; leave-one-run-out RMSE "
            f"{self.loro_rmse:.3g} vs {self.empty_rmse:.3g} {self.unit} without)"
        )
        if self.terms == ("v^2",) and self.coef["v^2"] < 0 and self.unit == "N":
            cda = -2.0 * self.coef["v^2"] / 1.2
            text += f"; a drag-like force, C_d A = {cda:.3g} m^2 at rho = 1.2 kg/m^3"
        return text


def _effective_fraction(residuals: Sequence[np.ndarray]) -> float:
    """N_eff / N from the pooled lag-1 autocorrelation of per-run residuals (AR(1))."""
    lagged = sum(float(e[1:] @ e[:-1]) for e in residuals if len(e) > 1)
    squares = sum(float(e[:-1] @ e[:-1]) for e in residuals if len(e) > 1)
    rho = min(max(lagged / squares if squares > 0 else 0.0, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


@dataclasses.dataclass(frozen=True)
class _Pool:
    """The braking-window samples of every run, stacked: target ``y``, library ``X``, and the
    row offsets ``bounds`` of the runs (``n_runs + 1`` values)."""

    y: np.ndarray
    X: np.ndarray
    bounds: np.ndarray

    @property
    def n(self) -> int:
        return len(self.y)

    @property
    def n_runs(self) -> int:
        return len(self.bounds) - 1

    def run_slices(self):
        """(first row, end row) of each run."""
        return zip(self.bounds, self.bounds[1:], strict=False)

    def fit(self, cols: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(least-squares coefficients, residual) of ``y`` on the columns ``cols``."""
        if not cols:
            return np.zeros(0), self.y.copy()
        A = self.X[:, cols]
        beta = np.linalg.lstsq(A, self.y, rcond=None)[0]
        return beta, self.y - A @ beta

    def loro_errors(self, cols: list[int]) -> np.ndarray:
        """Leave-one-run-out prediction errors (in-sample errors with fewer than 2 runs)."""
        if not cols or self.n_runs < 2:
            return self.fit(cols)[1]
        errors = []
        for a, b in self.run_slices():
            train = np.r_[0:a, b : self.n]
            beta = np.linalg.lstsq(self.X[train][:, cols], self.y[train], rcond=None)[0]
            errors.append(self.y[a:b] - self.X[a:b, cols] @ beta)
        return np.concatenate(errors)

    def loro_rmse(self, cols: list[int]) -> float:
        """RMS of :meth:`loro_errors` [target unit]."""
        return float(np.sqrt(np.mean(self.loro_errors(cols) ** 2)))


def measured_speed(measured: pd.DataFrame, aligned: pd.DataFrame) -> np.ndarray | None:
    """The measured forward speed [m/s] on the rows of ``aligned``, or None without wheels.

    The mean of the measured front and rear wheel spin rates [rad/s] times the model's
    effective rolling radius ``v_sim / mean(omega_sim)`` [m] of the aligned simulation, sample
    by sample (NaN where the simulated wheels stand still). None when ``measured`` or
    ``aligned`` lacks ``omega_front_radps`` / ``omega_rear_radps`` or ``aligned`` lacks
    ``speed_mps``.
    """
    names = (*WHEEL_SPEEDS, "speed_mps")
    if any(w not in measured for w in WHEEL_SPEEDS) or any(c not in aligned for c in names):
        return None
    t = measured["time_s"].to_numpy(dtype=float)
    rows = aligned["time_s"].to_numpy(dtype=float)
    spin_meas = np.mean([np.interp(rows, t, measured[w].to_numpy(float)) for w in WHEEL_SPEEDS], 0)
    spin_sim = np.mean([aligned[w].to_numpy(float) for w in WHEEL_SPEEDS], axis=0)
    v_sim = aligned["speed_mps"].to_numpy(dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.where(np.abs(spin_sim) > 1e-3, v_sim / spin_sim, np.nan)
    return spin_meas * radius


def _window_rows(run, aligned, res, window, speed, max_mismatch):
    """(rows of ``aligned`` in the window, the aligned simulation with the speed the terms use,
    that speed: "simulated" or "measured")."""
    start_s, end_s, min_speed_mps = window
    v_sim = aligned["speed_mps"].to_numpy()
    keep = (res["t_rel_s"].to_numpy() >= start_s) & (res["t_rel_s"].to_numpy() <= end_s)
    keep &= v_sim >= min_speed_mps
    v_meas = measured_speed(run.data, aligned) if speed == "measured" else None
    if v_meas is None:
        return keep, aligned, "simulated"
    with np.errstate(invalid="ignore"):
        keep &= np.isfinite(v_meas) & (v_meas >= min_speed_mps)
        keep &= np.abs(v_meas - v_sim) < max_mismatch * v_sim
    for wheel in ("front", "rear"):  # a sliding tyre's force follows its load (docstring)
        if f"slip_{wheel}" in aligned:
            keep &= np.abs(aligned[f"slip_{wheel}"].to_numpy()) <= MAX_SLIP
    return keep, aligned.assign(speed_mps=np.where(keep, v_meas, v_sim)), "measured"


def _pool_braking_window(runs, frames, t_b_sim, signal, scale, terms, window, speed, mismatch):
    """(:class:`_Pool`, term units, the speed the pooled terms are on) of the runs' samples in
    ``window`` = (start_s, end_s, min_speed_mps), the terms on the ``speed`` (see
    :func:`_window_rows`); runs with fewer than 10 samples there are skipped."""
    ys, xs, units, used = [], [], {}, set()
    for run in runs:
        sim = frames.get(getattr(run, "run_id", None))
        if sim is None:
            sim = frames[run.braking_level]
        if signal not in run.data or signal not in sim:
            raise ValueError(f"run {getattr(run, 'run_id', '?')}: no column {signal!r}")
        res = residual_series(run.data, sim, [signal], run.t_brake_s, t_b_sim)
        aligned = aligned_simulation(run.data, sim, run.t_brake_s, t_b_sim)
        keep, aligned, on = _window_rows(run, aligned, res, window, speed, mismatch)
        if keep.sum() < 10:
            continue
        used.add(on)
        library = feature_library(aligned[keep].reset_index(drop=True), terms)
        units.update(library.attrs["units"])
        xs.append(library.to_numpy())
        ys.append(scale * res[signal].to_numpy()[keep])
    if not ys:
        raise ValueError(f"no run has samples of {signal} in the braking window")
    bounds = np.cumsum([0] + [len(v) for v in ys])
    on = "measured" if used == {"measured"} else "mixed" if len(used) > 1 else "simulated"
    return _Pool(np.concatenate(ys), np.vstack(xs), bounds), units, on


def _subset_table(pool: _Pool, terms: tuple, max_terms: int, n_eff: float):
    """(every subset of at most ``max_terms`` terms with its BIC and leave-one-run-out RMSE,
    sorted by that RMSE then size; the empty model's BIC)."""

    def bic(rss, k):
        return n_eff * math.log(max(rss, 1e-300) / pool.n) + k * math.log(n_eff)

    rows = []
    for k in range(0, min(max_terms, len(terms)) + 1):
        for cols in combinations(range(len(terms)), k):
            beta, e = pool.fit(list(cols))
            rows.append(
                {
                    "terms": " + ".join(terms[c] for c in cols) or "(none)",
                    "k": k,
                    "bic": bic(float(e @ e), k),
                    "loro_rmse": pool.loro_rmse(list(cols)),
                    "cols": cols,
                    "beta": beta,
                }
            )
    table = pd.DataFrame(rows)
    empty_bic = float(table.loc[table.k == 0, "bic"].iloc[0])
    table["delta_bic"] = table["bic"] - empty_bic
    return table.sort_values(["loro_rmse", "k"]).reset_index(drop=True), empty_bic


def _one_standard_error_pick(table: pd.DataFrame, pool: _Pool) -> pd.Series:
    """The sparsest subset whose leave-one-run-out MSE is within one standard error of the
    best one's (one-standard-error rule, Breiman et al. 1984); ``table`` sorted best first."""
    e_best = pool.loro_errors(list(table.iloc[0]["cols"]))
    mse_best = float(np.mean(e_best**2))
    se = float(np.std(e_best**2)) / math.sqrt(max(pool.n * _effective_fraction([e_best]), 1.0))
    within = table[table.loro_rmse**2 <= mse_best + se]
    return within.sort_values(["k", "loro_rmse"]).iloc[0]


def best_subset_residual_law(
    runs,
    frames: dict,
    t_b_sim: float,
    signal: str = "ax_deck_mps2",
    *,
    scale: float = 1.0,
    target: str | None = None,
    unit: str | None = None,
    terms: Sequence[str] | None = None,
    start_s: float = 0.1,
    end_s: float = 2.0,
    min_speed_mps: float = 0.5,
    max_terms: int = 3,
    speed: str | None = None,
    max_speed_mismatch: float = MAX_SPEED_MISMATCH,
) -> ResidualLaw:
    """Best-subset law of one residual over the braking phase, all runs pooled.

    Window, selection and significance: see the module docstring
    (:mod:`scooter_drake.diagnosis.laws`).

    Parameters
    ----------
    runs : sequence of PreparedRun-like
        ``.data`` (with ``time_s`` and ``signal``), ``.t_brake_s`` [s], ``.braking_level``.
    frames : dict
        Simulations by braking level (``simulate_levels``) or by run id, with the library's
        source columns (``speed_mps``, ``brake``, ``slip_*``, ``fz_*_N``, ``pitch_deck_rad``).
    t_b_sim : float
        Braking onset of the simulations [s].
    signal, scale, target, unit : str, float, str, str
        Residual column, its factor (e.g. the total mass [kg]), the law's name and unit.
    terms : sequence of str, optional
        Candidate terms (default :data:`FORCE_LAW_TERMS` for ``ax_deck_mps2``, else
        :data:`BODY_LAW_TERMS`); ``max_terms`` the largest subset.
    start_s, end_s, min_speed_mps : float
        The window: ``t_b + start_s`` to ``t_b + end_s`` [s] while ``v >= min_speed_mps``.
    speed : {"simulated", "measured"}, optional
        The speed the terms are evaluated on (see the module docstring): the aligned
        simulation's (simulation error) or the measured wheel speeds' (equation error, the
        window then also needs ``|v_meas - v_sim| < max_speed_mismatch * v_sim`` [-] and
        rolling simulated wheels). Default ``"measured"`` for ``ax_deck_mps2`` (the force law),
        ``"simulated"`` for the other signals.

    Returns
    -------
    ResidualLaw

    Raises
    ------
    ValueError
        No run with samples in the window, ``signal`` absent, unknown term or ``speed``.
    """
    if speed is None:
        speed = "measured" if signal == "ax_deck_mps2" else "simulated"
    if speed not in ("simulated", "measured"):
        raise ValueError(f"speed = {speed!r}: expected 'simulated' or 'measured'")
    if terms is None:
        terms = FORCE_LAW_TERMS if signal == "ax_deck_mps2" else BODY_LAW_TERMS
    terms = tuple(terms)
    window = (start_s, end_s, min_speed_mps)
    pool, units, speed = _pool_braking_window(
        runs, frames, t_b_sim, signal, scale, terms, window, speed, max_speed_mismatch
    )
    law = _select_law(pool, terms, max_terms)
    return ResidualLaw(
        target=target or f"the {signal} residual",
        unit=unit or "1",
        units=units,
        window=_window_text(window, speed, max_speed_mismatch),
        selection="one-standard-error rule on the leave-one-run-out error",
        speed=speed,
        pool=pool,
        library_terms=terms,
        **law,
    )


def _select_law(pool: _Pool, terms: tuple, max_terms: int) -> dict:
    """The selected subset's fields of :class:`ResidualLaw` (terms, coef, r2, delta_bic,
    loro_rmse, empty_rmse, n, n_runs, subsets)."""
    y, n = pool.y, pool.n
    _, full = pool.fit(list(range(len(terms))))
    n_eff = max(n * _effective_fraction([full[a:b] for a, b in pool.run_slices()]), 2.0)
    table, empty_bic = _subset_table(pool, terms, max_terms, n_eff)
    pick = _one_standard_error_pick(table, pool)
    cols = list(pick["cols"])
    _, e = pool.fit(cols)
    r2 = 1.0 - float(e @ e) / float(((y - y.mean()) ** 2).sum()) if n > 1 else 0.0
    return {
        "terms": tuple(terms[c] for c in cols),
        "coef": {terms[c]: float(b) for c, b in zip(cols, pick["beta"], strict=True)},
        "r2": r2,
        "delta_bic": float(pick["bic"]) - empty_bic,
        "loro_rmse": pool.loro_rmse(cols),
        "empty_rmse": float(np.sqrt(np.mean(y**2))),
        "n": n,
        "n_runs": pool.n_runs,
        "n_eff": n_eff,
        "subsets": table.drop(columns=["cols", "beta"]),
    }


def _window_text(window, speed: str, mismatch: float) -> str:
    start_s, end_s, min_speed_mps = window
    text = f"braking phase t_b + {start_s:g} s to t_b + {end_s:g} s or v < {min_speed_mps:g} m/s"
    if speed != "simulated":
        text += (
            f", terms on the measured wheel speed where it is within {100 * mismatch:g} % of"
            " the simulated one and the wheels roll"
        )
        text += " (runs without wheel speeds: the simulated speed)" if speed == "mixed" else ""
    return text
