"""Sparse regression of a residual on a library of candidate physical terms (SINDy-style).

The model's residual ``y`` (e.g. a longitudinal residual force, or a gyro residual) is written
as a sparse linear combination of candidate terms ``Theta(x) xi`` built from the simulated
states and inputs (:func:`feature_library`), and the sparse ``xi`` is found by sequentially
thresholded least squares (STLSQ) as in Brunton, Proctor, Kutz, *Discovering governing
equations from data by sparse identification of nonlinear dynamical systems*, PNAS 113 (2016)
3932-3937, doi:10.1073/pnas.1517384113: least squares, zero every coefficient below the
threshold, refit on the rest, repeat until the support stops changing.

Pure numpy / scipy / pandas (pysindy is not a dependency). Design:

* **scaling** - with a constant column in the library (``1``), the other columns are
  standardised (centred, divided by their sd) and the target likewise, STLSQ runs on these
  with the intercept free, and a term is kept when its scaled coefficient
  ``|xi_j| = |beta_j| sd(x_j) / sd(y)`` is at least ``threshold``; the constant is then kept
  when ``|intercept| / rms(y) >= threshold`` (the intercept of the physical model). Centring
  keeps a large-mean feature (a normal load of ~400 N) from posing as the constant. Without a
  constant column the columns and the target are divided by their RMS (no centring: a model
  through the origin). Either way the threshold is dimensionless (roughly: the share of the
  target's variation a term must carry), and the coefficients are reported in physical units
  (``coef_``: target unit per feature unit) after an ordinary least-squares refit on the
  selected support.
* **ridge** - ``alpha`` (default 1e-3) adds ``alpha * n * ||xi||^2`` in scaled units (relative
  to the unit diagonal of the scaled Gram matrix / n) during the thresholding iterations, to
  tame near-collinear libraries; the final coefficients are an ordinary least-squares refit
  on the selected support (debiased).
* **threshold selection** (``threshold=None``) - a path of thresholds from 0 to above the
  largest scaled least-squares coefficient (``n_thresholds`` values, log-spaced), one STLSQ
  fit each, and the support minimising the criterion (ties: the sparsest), at the middle
  threshold of the run of thresholds giving that support (its edges are where the support
  changes, so resamples there would flip it):

  - ``"bic"`` (default) ``n_e ln(RSS / n) + k ln(n_e)``; ``"aic"`` ``n_e ln(RSS / n) + 2 k``,
    with ``k`` the number of non-zero terms and ``n_e`` the effective sample size of the
    errors: ``n (1 - rho_1) / (1 + rho_1)`` from the lag-1 autocorrelation ``rho_1`` of the
    full least-squares fit's residual (AR(1) approximation; ``n_e = n`` for white errors or
    ``effective_n=False``). Time-series errors are autocorrelated and plain BIC would then
    keep spurious terms.
  - ``"cv"``: blocked K-fold cross-validation (``cv_folds`` contiguous blocks, so that
    neighbouring, correlated samples do not leak between training and test), minimum mean
    squared prediction error; ties go to the sparser model.

  The empty model (all zeros) is on the path, so pure noise selects no term (or the constant
  alone when the noise has a clear mean).
* **stability** - a moving-block bootstrap (``n_bootstrap`` resamples of blocks of
  ``block_length`` samples; default ``ceil(n^(1/3))``, at least 1 % of ``n``) refits STLSQ at
  the selected threshold; ``stability_`` is the fraction of resamples in which each term is
  selected, ``stable_features_`` those selected in at least ``stability_level`` (0.8).
* **aliases** - a library column that is (numerically: orthogonal part below 1e-6 of its
  norm) a linear combination of earlier ones is dropped before the fit and listed in
  ``aliases_`` (dropped -> the columns it combines): ``v|v|`` is ``v^2`` when the scooter
  never reverses, ``Fz_rear`` is ``m g * 1 - Fz_front`` for a model without vertical
  dynamics. Library order therefore decides which name survives (``1`` and ``v^2`` first).
  All-zero columns are dropped as well. Nearly (not exactly) collinear terms stay; the ridge
  and the bootstrap stability are the guard against them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .residuals import _delayed, _finite_array, _require_columns, _smoothed_derivative, _time_base

__all__ = [
    "BODY_LAW_TERMS",
    "DEFAULT_LIBRARY_DELAYS_S",
    "FORCE_LAW_TERMS",
    "ResidualLaw",
    "braking_residual_law",
    "SparseResidualModel",
    "describe",
    "describe_residuals",
    "feature_library",
    "longitudinal_force_residual",
    "stlsq",
    "wheel_force_residual",
]

TIME = "time_s"
# A column whose part orthogonal to the earlier columns is below this fraction of its norm is
# a linear combination of them (an alias) and is dropped.
_ALIAS_TOL = 1e-6
#: Brake delays of :func:`feature_library` [s].
DEFAULT_LIBRARY_DELAYS_S: tuple[float, ...] = (0.05,)


# --------------------------------------------------------------------------------------------
# targets
# --------------------------------------------------------------------------------------------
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
        _require_columns(residual, [column], "residual")
        residual = residual[column]
    a = _finite_array(residual, "acceleration residual")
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
    _require_columns(residual, [TIME, column], "residual")
    t = _time_base(residual[TIME], "time_s")
    w = _finite_array(residual[column], column)
    dw = _smoothed_derivative(t, w, smoothing_s)
    return pd.Series(
        float(total_mass_kg) * float(wheel_radius_m) * dw, index=residual.index, name="F_res_N"
    )


# --------------------------------------------------------------------------------------------
# library
# --------------------------------------------------------------------------------------------
def _library_terms(sim: pd.DataFrame, delays: Sequence[float]) -> dict[str, tuple]:
    """name -> (source columns, unit, builder(t) -> array)."""
    c = {name: sim[name] for name in sim.columns}

    def arr(name):
        return _finite_array(c[name], name)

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
            lambda t, d=d: _delayed(t, arr("brake"), d),
        )
    terms["dbrake/dt"] = (("brake",), "1/s", lambda t: np.gradient(arr("brake"), t))
    terms["pitch"] = (("pitch_deck_rad",), "rad", lambda t: arr("pitch_deck_rad"))
    terms["pitch_rate"] = (
        ("pitch_deck_rad",),
        "rad/s",
        lambda t: _smoothed_derivative(t, arr("pitch_deck_rad"), 0.05),
    )
    # products where meaningful: linear tyre force (slip x load), speed-dependent brake friction
    for w in ("front", "rear"):
        terms[f"slip_{w}*Fz_{w}"] = (
            (f"slip_{w}", f"fz_{w}_N"),
            "N",
            lambda t, w=w: arr(f"slip_{w}") * arr(f"fz_{w}_N"),
        )
    terms["brake*v"] = (("brake", "speed_mps"), "m/s", lambda t: arr("brake") * arr("speed_mps"))
    return terms


def feature_library(
    simulated: pd.DataFrame,
    columns: Sequence[str] | None = None,
    brake_delays_s: Sequence[float] = DEFAULT_LIBRARY_DELAYS_S,
) -> pd.DataFrame:
    """Candidate terms for :class:`SparseResidualModel` from the simulated states and inputs.

    Terms (name [unit] <- source columns):

    ``1`` [1]; ``v`` [m/s], ``v^2`` [(m/s)^2], ``v|v|`` [(m/s)^2] (sign-preserving drag form)
    <- ``speed_mps``; ``slip_front``, ``slip_rear`` [1]; ``Fz_front``, ``Fz_rear`` [N]
    <- ``fz_*_N``; ``Fx_front``, ``Fx_rear`` [N] <- ``fx_*_N``; ``brake`` [1],
    ``brake(t-50ms)`` [1] (one per ``brake_delays_s``: ``brake(t - d)``, held at the first value
    before the record), ``dbrake/dt`` [1/s] (central differences); ``pitch`` [rad],
    ``pitch_rate`` [rad/s] (Savitzky-Golay, 50 ms) <- ``pitch_deck_rad``; products
    ``slip_front*Fz_front``, ``slip_rear*Fz_rear`` [N] (linear tyre force ~ C slip Fz) and
    ``brake*v`` [m/s] (speed-dependent brake friction).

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
    _require_columns(simulated, [TIME], "simulated")
    t = _time_base(simulated[TIME], "simulated time_s")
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


# --------------------------------------------------------------------------------------------
# STLSQ
# --------------------------------------------------------------------------------------------
def _solve_gram(gram: np.ndarray, b: np.ndarray, n: int, alpha: float) -> np.ndarray:
    if gram.shape[0] == 0:
        return np.zeros(0)
    if alpha > 0:
        gram = gram + alpha * n * np.eye(gram.shape[0])
    return np.linalg.lstsq(gram, b, rcond=1e-12)[0]


def _stlsq_gram(gram, b, n, threshold, alpha, max_iter) -> np.ndarray:
    p = gram.shape[0]
    support = np.ones(p, dtype=bool)
    xi = np.zeros(p)
    xi[support] = _solve_gram(gram, b, n, alpha)
    for _ in range(max_iter):
        new = support & (np.abs(xi) >= threshold)
        if np.array_equal(new, support):
            break
        support = new
        xi = np.zeros(p)
        if support.any():
            xi[support] = _solve_gram(gram[np.ix_(support, support)], b[support], n, alpha)
    support = support & (np.abs(xi) >= threshold)
    xi = np.zeros(p)
    if support.any():
        xi[support] = _solve_gram(gram[np.ix_(support, support)], b[support], n, 0.0)
    return xi


def stlsq(
    theta: np.ndarray, y: np.ndarray, threshold: float, alpha: float = 0.0, max_iter: int = 20
) -> np.ndarray:
    """Sequentially thresholded least squares (Brunton et al. 2016), on given columns.

    Least squares (ridge when ``alpha > 0``), zero the coefficients with ``|xi| < threshold``,
    refit on the remaining columns, until the support stops changing (at most ``max_iter``
    rounds); then an ordinary least-squares refit on the final support. Solved through the
    normal equations (``theta`` is formed once into its Gram matrix: each round costs
    O(p^3), independent of n), which is accurate for the RMS-scaled, de-aliased library of
    :class:`SparseResidualModel`.

    Parameters
    ----------
    theta : numpy.ndarray, shape (n, p)
        Library (already scaled: the threshold applies to these coefficients).
    y : numpy.ndarray, shape (n,)
        Target.
    threshold : float
        Smallest kept ``|xi|`` (>= 0).
    alpha : float
        Ridge weight relative to ``n`` (``alpha * n * ||xi||^2``).
    max_iter : int
        Largest number of thresholding rounds.

    Returns
    -------
    numpy.ndarray, shape (p,)
    """
    theta = np.asarray(theta, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if theta.ndim != 2 or y.ndim != 1 or theta.shape[0] != y.shape[0]:
        raise ValueError(f"theta (n, p) and y (n,) mismatch: {theta.shape} and {y.shape}")
    return _stlsq_gram(theta.T @ theta, theta.T @ y, len(y), threshold, alpha, max_iter)


def _effective_n(e: np.ndarray) -> float:
    n = len(e)
    d = e - e.mean()
    den = float(d @ d)
    if den <= 0:
        return float(n)
    rho1 = float(np.clip(d[1:] @ d[:-1] / den, 0.0, 0.99))
    return max(n * (1.0 - rho1) / (1.0 + rho1), 2.0)


class SparseResidualModel:
    """Sparse linear model of a residual on named candidate terms (STLSQ, sklearn-like).

    Parameters
    ----------
    threshold : float, optional
        Dimensionless threshold on the standardised coefficients (see the module docstring);
        ``None`` selects it on a path by ``criterion``.
    alpha : float
        Ridge weight of the thresholding iterations (relative to ``n``; 0: plain least
        squares). Default 1e-3: simulated libraries are nearly collinear (condition numbers
        ~1e4-1e5: ``Fz_rear ~ m g - Fz_front``, ``slip * Fz`` against ``slip``), and plain least
        squares then gives large, cancelling coefficients along the near-null directions that
        survive the threshold while the true small terms are cut; a ridge of 1e-4-1e-3 removes
        them and barely shrinks well-determined terms (the final refit is unpenalised anyway).
    criterion : {"bic", "aic", "cv"}
        Threshold selection when ``threshold is None``.
    n_thresholds : int
        Path length.
    effective_n : bool
        Use the AR(1) effective sample size of the errors in AIC/BIC.
    cv_folds : int
        Contiguous folds of ``"cv"``.
    n_bootstrap : int
        Moving-block bootstrap resamples of the stability analysis (0: none).
    block_length : int, optional
        Bootstrap block length [samples]; default ``max(ceil(n^(1/3)), n // 100)``.
    stability_level : float
        Selection frequency a term needs to count as stable.
    max_iter : int
        STLSQ rounds.
    random_state : int or numpy.random.Generator, optional
        Seed of the bootstrap.

    Attributes
    ----------
    coef_ : pandas.Series
        Coefficient of every input column in physical units (target unit / feature unit; 0 for
        unselected, dropped or aliased columns).
    active_features_ : list of str
        Selected terms, in library order.
    score_ : float
        R^2 of the fit on the training data, ``1 - RSS / sum((y - mean y)^2)``.
    threshold_ : float
        Threshold used.
    path_ : pandas.DataFrame
        The threshold path: ``threshold``, ``n_terms``, ``terms``, ``rss``, ``aic``, ``bic``,
        ``cv_mse`` (NaN unless ``"cv"``), ``selected``.
    stability_ : pandas.Series
        Bootstrap selection frequency of each fitted column (NaN without bootstrap).
    coef_sd_ : pandas.Series
        Bootstrap sd of the physical coefficients.
    stable_features_ : list of str
        Active terms selected in at least ``stability_level`` of the resamples.
    aliases_ : dict of str to str
        Column dropped as a linear combination of earlier ones -> those columns joined by
        ``" + "`` (``""`` for an all-zero column).
    units_ : dict of str to str
        Feature units (from ``X.attrs["units"]`` of :func:`feature_library`).
    n_samples_ : int
    """

    def __init__(
        self,
        threshold: float | None = None,
        alpha: float = 1e-3,
        *,
        criterion: str = "bic",
        n_thresholds: int = 40,
        effective_n: bool = True,
        cv_folds: int = 5,
        n_bootstrap: int = 50,
        block_length: int | None = None,
        stability_level: float = 0.8,
        max_iter: int = 20,
        random_state=0,
    ):
        self.threshold = threshold
        self.alpha = alpha
        self.criterion = criterion
        self.n_thresholds = n_thresholds
        self.effective_n = effective_n
        self.cv_folds = cv_folds
        self.n_bootstrap = n_bootstrap
        self.block_length = block_length
        self.stability_level = stability_level
        self.max_iter = max_iter
        self.random_state = random_state

    # -- helpers ---------------------------------------------------------------------------
    def _check_params(self) -> None:
        if self.threshold is not None and not (
            math.isfinite(self.threshold) and self.threshold >= 0
        ):
            raise ValueError(f"threshold must be None or finite >= 0, got {self.threshold!r}")
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"alpha must be finite and >= 0, got {self.alpha!r}")
        if self.criterion not in ("bic", "aic", "cv"):
            raise ValueError(f"criterion must be 'bic', 'aic' or 'cv', got {self.criterion!r}")
        if self.n_thresholds < 2:
            raise ValueError("n_thresholds must be >= 2")
        if self.cv_folds < 2:
            raise ValueError("cv_folds must be >= 2")
        if self.n_bootstrap < 0:
            raise ValueError("n_bootstrap must be >= 0")

    @staticmethod
    def _prepare(X, y):
        if not isinstance(X, pd.DataFrame):
            raise ValueError("X must be a pandas DataFrame of named features")
        if X.shape[1] == 0:
            raise ValueError("X has no feature column")
        if len(set(X.columns)) != X.shape[1]:
            raise ValueError("X has duplicated column names")
        yv = _finite_array(y, "y").ravel()
        if len(yv) != len(X):
            raise ValueError(f"X has {len(X)} rows but y has {len(yv)} values")
        xv = np.column_stack([_finite_array(X[c], f"feature {c}") for c in X.columns])
        if len(yv) < 3:
            raise ValueError("need at least 3 samples")
        return xv, yv

    def _standardise(self, xv: np.ndarray, y: np.ndarray) -> dict:
        """Scaled Gram matrix of the thresholding problem (see the module docstring)."""
        n = len(y)
        ci = self._const
        if ci is None:  # no constant column: uncentred, RMS-scaled columns and target
            sx = np.sqrt(np.mean(xv * xv, axis=0))
            sx[sx == 0] = 1.0
            sy = float(np.sqrt(np.mean(y * y))) or 1.0
            th = xv / sx
            return {
                "others": np.arange(xv.shape[1]),
                "gram": th.T @ th,
                "b": th.T @ (y / sy),
                "sx": sx,
                "sy": sy,
                "mx": None,
                "n": n,
            }
        others = np.array([j for j in range(xv.shape[1]) if j != ci], dtype=int)
        xo = xv[:, others]
        mx = xo.mean(axis=0)
        sx = xo.std(axis=0)
        sx[sx == 0] = 1.0
        ym = float(y.mean())
        sy = float(y.std()) or 1.0
        z = (xo - mx) / sx
        return {
            "others": others,
            "gram": z.T @ z,
            "b": z.T @ ((y - ym) / sy),
            "sx": sx,
            "sy": sy,
            "mx": mx,
            "ym": ym,
            "rms_y": float(np.sqrt(np.mean(y * y))) or 1.0,
            "n": n,
        }

    def _solve_threshold(self, xv: np.ndarray, y: np.ndarray, prep: dict, lam: float):
        """Physical coefficients (full length) of the STLSQ support at threshold ``lam``.

        The refits are cached per support in ``prep`` (a path visits few supports).
        """
        xi = _stlsq_gram(prep["gram"], prep["b"], prep["n"], lam, self.alpha, self.max_iter)
        cols = list(prep["others"][xi != 0])
        if prep["mx"] is not None:
            beta_o = xi * prep["sy"] / prep["sx"]
            intercept = prep["ym"] - float(beta_o @ prep["mx"])
            if abs(intercept) / prep["rms_y"] >= lam:
                cols.append(self._const)
        key = tuple(sorted(int(c) for c in cols))
        cache = prep.setdefault("cache", {})
        if key not in cache:
            beta = np.zeros(xv.shape[1])
            if key:
                beta[list(key)] = np.linalg.lstsq(xv[:, list(key)], y, rcond=None)[0]
            cache[key] = beta
        return cache[key].copy()

    def _fit_scaled(self, xv, y, threshold):
        return self._solve_threshold(xv, y, self._standardise(xv, y), threshold)

    def _fit_path(self, xv, y, thresholds) -> list[np.ndarray]:
        prep = self._standardise(xv, y)
        return [self._solve_threshold(xv, y, prep, lam) for lam in thresholds]

    def _thresholds(self, xv, y) -> np.ndarray:
        prep = self._standardise(xv, y)
        xi = np.abs(np.linalg.lstsq(prep["gram"], prep["b"], rcond=1e-12)[0])
        top = float(xi.max()) if xi.size else 0.0
        if prep["mx"] is not None:
            full = np.linalg.lstsq(xv, y, rcond=None)[0]
            top = max(top, abs(float(full[self._const])) / prep["rms_y"])
        top = top if top > 0 else 1.0
        grid = np.geomspace(top * 1e-4, top * 1.05, self.n_thresholds - 1)
        return np.concatenate([[0.0], grid])

    # -- API -------------------------------------------------------------------------------
    def fit(self, X: pd.DataFrame, y) -> SparseResidualModel:
        """Fit the sparse model.

        Parameters
        ----------
        X : pandas.DataFrame
            Named features (e.g. :func:`feature_library`), one row per sample.
        y : array_like
            Target, same length [target unit].

        Returns
        -------
        SparseResidualModel
            ``self``.

        Raises
        ------
        ValueError
            Not a DataFrame, mismatched lengths, NaN/inf, bad parameters.
        """
        self._check_params()
        xv_all, y = self._prepare(X, y)
        names_all = list(X.columns)
        self.units_ = dict(X.attrs.get("units", {}))
        self.n_samples_ = n = len(y)

        # drop all-zero columns and columns (numerically) in the span of earlier ones
        keep: list[int] = []
        aliases: dict[str, str] = {}
        basis = np.zeros((n, 0))
        for j in range(xv_all.shape[1]):
            x = xv_all[:, j]
            norm = float(np.sqrt(x @ x))
            if norm == 0:
                aliases[names_all[j]] = ""
                continue
            rest = x - basis @ (basis.T @ x) if basis.shape[1] else x
            rest = rest - basis @ (basis.T @ rest) if basis.shape[1] else rest
            if float(np.sqrt(rest @ rest)) < _ALIAS_TOL * norm:
                c = np.linalg.lstsq(xv_all[:, keep], x, rcond=None)[0]
                big = np.abs(c) * np.sqrt(np.sum(xv_all[:, keep] ** 2, 0)) > 1e-6 * norm
                aliases[names_all[j]] = " + ".join(names_all[keep[i]] for i in np.flatnonzero(big))
                continue
            keep.append(j)
            basis = np.column_stack([basis, rest / np.sqrt(rest @ rest)])
        self.aliases_ = aliases
        xv = xv_all[:, keep]
        names = [names_all[j] for j in keep]
        consts = [k for k in range(len(keep)) if np.ptp(xv[:, k]) == 0]
        self._const = consts[0] if consts else None
        self.feature_names_in_ = names_all
        self._names = names

        # full least-squares fit: effective n of its errors
        full = _solve_ls(xv, y)
        n_e = _effective_n(y - xv @ full) if self.effective_n else float(n)

        rows = []
        if self.threshold is None:
            cv_err = self._cv_errors(xv, y) if self.criterion == "cv" else None
            seen: dict[tuple, int] = {}
            lams = self._thresholds(xv, y)
            for k, (lam, beta) in enumerate(zip(lams, self._fit_path(xv, y, lams), strict=True)):
                support = tuple(np.flatnonzero(beta))
                rss = float(np.sum((y - xv @ beta) ** 2))
                kk = len(support)
                lr = n_e * math.log(max(rss, 1e-300) / n)
                rows.append(
                    {
                        "threshold": lam,
                        "n_terms": kk,
                        "terms": ", ".join(names[i] for i in support),
                        "rss": rss,
                        "aic": lr + 2 * kk,
                        "bic": lr + kk * math.log(n_e),
                        "cv_mse": cv_err[k] if cv_err is not None else math.nan,
                        "selected": False,
                        "_support": support,
                    }
                )
                seen.setdefault(support, len(rows) - 1)
            path = pd.DataFrame(rows)
            score = path["cv_mse"] if self.criterion == "cv" else path[self.criterion]
            best = float(score.min())
            tol = 1e-12 * max(1.0, abs(best))
            # ties -> the sparsest (largest threshold) model; then the middle of the run of
            # thresholds giving that support (the edge of the run is the least stable point)
            last = int(np.flatnonzero(score.to_numpy() <= best + tol)[-1])
            same = [i for i, r in enumerate(rows) if r["_support"] == rows[last]["_support"]]
            idx = same[len(same) // 2]
            path.loc[idx, "selected"] = True
            self.threshold_ = float(path.loc[idx, "threshold"])
            self.path_ = path.drop(columns="_support")
        else:
            self.threshold_ = float(self.threshold)
            self.path_ = pd.DataFrame(
                columns=["threshold", "n_terms", "terms", "rss", "aic", "bic", "cv_mse", "selected"]
            )

        beta = self._fit_scaled(xv, y, self.threshold_)
        coef = pd.Series(0.0, index=names_all, dtype=float)
        coef[names] = beta
        self.coef_ = coef
        self.active_features_ = [nm for nm, b in zip(names, beta, strict=True) if b != 0]
        self.score_ = self._r2(y, xv @ beta)

        # bootstrap stability
        self.stability_ = pd.Series(math.nan, index=names_all, dtype=float)
        self.coef_sd_ = pd.Series(math.nan, index=names_all, dtype=float)
        self.stable_features_ = list(self.active_features_) if self.n_bootstrap == 0 else []
        if self.n_bootstrap > 0:
            rng = np.random.default_rng(self.random_state)
            L = self.block_length or max(int(math.ceil(n ** (1 / 3))), n // 100, 1)
            L = int(min(max(L, 1), n))
            n_blocks = int(math.ceil(n / L))
            picks = np.zeros(len(names))
            draws = np.zeros((self.n_bootstrap, len(names)))
            for b in range(self.n_bootstrap):
                starts = rng.integers(0, n - L + 1, size=n_blocks)
                idx = (starts[:, None] + np.arange(L)[None, :]).ravel()[:n]
                bb = self._fit_scaled(xv[idx], y[idx], self.threshold_)
                picks += bb != 0
                draws[b] = bb
            self.stability_[names] = picks / self.n_bootstrap
            self.coef_sd_[names] = draws.std(axis=0, ddof=1) if self.n_bootstrap > 1 else 0.0
            self.stable_features_ = [
                f for f in self.active_features_ if self.stability_[f] >= self.stability_level
            ]
            self.block_length_ = L
        return self

    def _cv_errors(self, xv, y) -> np.ndarray:
        n = len(y)
        lams = self._thresholds(xv, y)
        folds = np.array_split(np.arange(n), self.cv_folds)
        err = np.zeros(len(lams))
        for test in folds:
            train = np.setdiff1d(np.arange(n), test)
            for k, beta in enumerate(self._fit_path(xv[train], y[train], lams)):
                err[k] += float(np.sum((y[test] - xv[test] @ beta) ** 2))
        return err / n

    @staticmethod
    def _r2(y, yhat) -> float:
        tss = float(np.sum((y - y.mean()) ** 2))
        rss = float(np.sum((y - yhat) ** 2))
        return 1.0 - rss / tss if tss > 0 else (1.0 if rss == 0 else 0.0)

    def _check_fitted(self):
        if not hasattr(self, "coef_"):
            raise ValueError("the model is not fitted: call fit(X, y) first")

    def predict(self, X: pd.DataFrame) -> np.ndarray:
        """Model output ``sum_j coef_j x_j`` [target unit].

        Parameters
        ----------
        X : pandas.DataFrame
            Must hold every active feature.

        Returns
        -------
        numpy.ndarray
        """
        self._check_fitted()
        if not isinstance(X, pd.DataFrame):
            raise ValueError("X must be a pandas DataFrame of named features")
        _require_columns(X, self.active_features_, "X")
        out = np.zeros(len(X))
        for f in self.active_features_:
            out += self.coef_[f] * _finite_array(X[f], f"feature {f}")
        return out

    def score(self, X: pd.DataFrame, y) -> float:
        """R^2 of the prediction on ``(X, y)``."""
        yv = _finite_array(y, "y").ravel()
        yhat = self.predict(X)
        if len(yv) != len(yhat):
            raise ValueError(f"X has {len(yhat)} rows but y has {len(yv)} values")
        return self._r2(yv, yhat)


def _solve_ls(theta, y):
    return np.linalg.lstsq(theta, y, rcond=None)[0]


def _coef_unit(target_unit: str, feature_unit: str) -> str:
    if feature_unit in ("", "1"):
        return target_unit
    return f"{target_unit} per {feature_unit}"


def describe(
    model: SparseResidualModel,
    target_name: str = "residual",
    target_unit: str = "1",
    units: dict | None = None,
) -> str:
    """One sentence naming the selected terms with coefficients and units.

    E.g. ``"the longitudinal residual force behaves like -0.31 * v|v| [N per (m/s)^2]
    (R^2 = 0.93; threshold 0.05 by BIC; bootstrap selection: v|v| 100 %)"``.

    Parameters
    ----------
    model : SparseResidualModel
        A fitted model.
    target_name : str
        Name of the target in the sentence.
    target_unit : str
        Unit of the target (e.g. ``"N"``, ``"rad/s"``).
    units : dict, optional
        Feature units overriding ``model.units_``.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        Model not fitted.
    """
    model._check_fitted()
    u = dict(model.units_)
    u.update(units or {})
    how = (
        f"threshold {model.threshold_:.3g} by {model.criterion.upper()}"
        if model.threshold is None
        else f"threshold {model.threshold_:.3g}"
    )
    if not model.active_features_:
        return (
            f"no candidate term explains the {target_name}: the selected model is empty "
            f"(R^2 = {model.score_:.2f}; {how})"
        )
    parts = []
    for k, f in enumerate(model.active_features_):
        c = float(model.coef_[f])
        sign = "-" if c < 0 else ("" if k == 0 else "+")
        mag = f"{abs(c):.3g}"
        unit = _coef_unit(target_unit, u.get(f, "?"))
        alias = [a for a, b in model.aliases_.items() if b == f]
        also = f" (= {', '.join(alias)} on these data)" if alias else ""
        term = f"{mag} [{unit}]" if f == "1" else f"{mag} * {f}{also} [{unit}]"
        parts.append(f"{sign}{term}" if k == 0 else f"{sign} {term}")
    text = f"the {target_name} behaves like " + " ".join(parts)
    text += f" (R^2 = {model.score_:.2f}; {how}"
    if model.n_bootstrap > 0:
        sel = ", ".join(f"{f} {100 * model.stability_[f]:.0f} %" for f in model.active_features_)
        unstable = [f for f in model.active_features_ if f not in model.stable_features_]
        text += f"; bootstrap selection: {sel}"
        if unstable:
            text += f"; unstable: {', '.join(unstable)}"
    return text + ")"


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
        ``target``, ``unit``, ``description`` (:func:`describe`), ``r2``, ``terms``,
        ``stable_terms``, ``threshold``.

    Raises
    ------
    ValueError
        No target signal in both frames, or the checks of the underlying functions.
    """
    from .residuals import _run_frame, aligned_simulation, residual_series

    data, t_b = _run_frame(run)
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


# --------------------------------------------------------------------------------------------
# pooled law of a residual over the braking phase (best subset, all runs together)
# --------------------------------------------------------------------------------------------
#: Terms of :func:`braking_residual_law` for the longitudinal residual force [N].
FORCE_LAW_TERMS: tuple[str, ...] = (
    "1",
    "v",
    "v^2",
    "brake",
    "slip_front*Fz_front",
    "slip_rear*Fz_rear",
)
#: ... and for a body (gyro) residual [rad/s].
BODY_LAW_TERMS: tuple[str, ...] = ("1", "v", "v^2", "brake", "pitch", "pitch_rate")
#: A law is reported as significant when its BIC is this much below the empty model's.
LAW_BIC_THRESHOLD = 10.0


@dataclasses.dataclass
class ResidualLaw:
    """The sparse law a residual follows over the braking phase of a set of runs.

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

    @property
    def significant(self) -> bool:
        return bool(self.terms) and self.delta_bic < -LAW_BIC_THRESHOLD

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
            unit = _coef_unit(self.unit, self.units.get(term, "1"))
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


def braking_residual_law(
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
) -> ResidualLaw:
    """Best-subset law of one residual over the braking phase, all runs pooled.

    The residual (measured - simulated, aligned at each run's onset, times ``scale``: the total
    mass turns the a_x residual into the longitudinal residual force [N]) is taken from
    ``start_s`` after the onset (past the onset transient, whose residual is timing) to
    ``end_s`` or until the simulated speed falls below ``min_speed_mps`` (a scooter at rest has
    no speed law). Pooling the runs of every level spans speeds from the cruise to the stop and
    several brake levels, which separates ``1``, ``v`` and ``v^2`` where one short window of one
    run cannot. Every subset of at most ``max_terms`` of ``terms`` is fitted by least squares and
    scored by its leave-one-run-out prediction error (each run predicted by the law fitted on
    the others); the sparsest subset within one standard error of the best is selected (terms
    that only absorb run-to-run differences do not predict a left-out run). It is reported
    significant when its ``BIC = N_eff ln(RSS / N) + k ln(N_eff)`` is more than
    ``LAW_BIC_THRESHOLD`` below the empty model's, ``N_eff`` from the lag-1 autocorrelation of
    the full-library fit's residual (the noise, if the library holds the law).

    Parameters
    ----------
    runs : sequence of PreparedRun-like
        ``.data`` (with ``time_s`` and ``signal``), ``.t_brake_s`` [s], ``.braking_level``.
    frames : dict
        Simulations by braking level (``simulate_levels``) or by run id, with the library's
        source columns (``speed_mps``, ``brake``, ``slip_*``, ``fz_*_N``, ``pitch_deck_rad``).
    t_b_sim : float
        Braking onset of the simulations [s].

    Returns
    -------
    ResidualLaw

    Raises
    ------
    ValueError
        No run with samples in the window, ``signal`` absent, unknown term.
    """
    from itertools import combinations

    from .residuals import aligned_simulation, residual_series

    if terms is None:
        terms = FORCE_LAW_TERMS if signal == "ax_deck_mps2" else BODY_LAW_TERMS
    terms = tuple(terms)
    ys, xs, units = [], [], {}
    for run in runs:
        sim = frames.get(getattr(run, "run_id", None))
        if sim is None:
            sim = frames[run.braking_level]
        if signal not in run.data or signal not in sim:
            raise ValueError(f"run {getattr(run, 'run_id', '?')}: no column {signal!r}")
        res = residual_series(run.data, sim, [signal], run.t_brake_s, t_b_sim)
        aligned = aligned_simulation(run.data, sim, run.t_brake_s, t_b_sim)
        keep = (res["t_rel_s"] >= start_s) & (res["t_rel_s"] <= end_s)
        keep &= aligned["speed_mps"].to_numpy() >= min_speed_mps
        if keep.sum() < 10:
            continue
        library = feature_library(aligned[keep.to_numpy()].reset_index(drop=True), terms)
        units.update(library.attrs["units"])
        xs.append(library.to_numpy())
        ys.append(scale * res[signal].to_numpy()[keep.to_numpy()])
    if not ys:
        raise ValueError(f"no run has samples of {signal} in the braking window")
    y, X = np.concatenate(ys), np.vstack(xs)
    n = len(y)
    bounds = np.cumsum([0] + [len(v) for v in ys])

    def fit(cols):
        if not cols:
            return np.zeros(0), y.copy()
        A = X[:, cols]
        beta = np.linalg.lstsq(A, y, rcond=None)[0]
        return beta, y - A @ beta

    _, full = fit(list(range(len(terms))))
    n_eff = max(
        n * _effective_fraction([full[a:b] for a, b in zip(bounds, bounds[1:], strict=False)]), 2.0
    )

    def bic(rss, k):
        return n_eff * math.log(max(rss, 1e-300) / n) + k * math.log(n_eff)

    def loro_errors(cols):
        if not cols or len(ys) < 2:
            return fit(cols)[1]
        errors = []
        for a, b in zip(bounds, bounds[1:], strict=False):
            train = np.r_[0:a, b:n]
            beta = np.linalg.lstsq(X[train][:, cols], y[train], rcond=None)[0]
            errors.append(y[a:b] - X[a:b, cols] @ beta)
        return np.concatenate(errors)

    def loro(cols):
        return float(np.sqrt(np.mean(loro_errors(cols) ** 2)))

    rows = []
    for k in range(0, min(max_terms, len(terms)) + 1):
        for cols in combinations(range(len(terms)), k):
            beta, e = fit(list(cols))
            rows.append(
                {
                    "terms": " + ".join(terms[c] for c in cols) or "(none)",
                    "k": k,
                    "bic": bic(float(e @ e), k),
                    "loro_rmse": loro(list(cols)),
                    "cols": cols,
                    "beta": beta,
                }
            )
    table = pd.DataFrame(rows)
    empty_bic = float(table.loc[table.k == 0, "bic"].iloc[0])
    table["delta_bic"] = table["bic"] - empty_bic
    # one-standard-error rule (Breiman et al. 1984) on the leave-one-run-out error: the sparsest
    # subset whose prediction MSE is within one standard error of the best one's (terms that
    # only soak up run-to-run differences do not predict a left-out run)
    table = table.sort_values(["loro_rmse", "k"]).reset_index(drop=True)
    best_cols = list(table.iloc[0]["cols"])
    e_best = loro_errors(best_cols)
    mse_best = float(np.mean(e_best**2))
    se = float(np.std(e_best**2)) / math.sqrt(max(n * _effective_fraction([e_best]), 1.0))
    within = table[table.loro_rmse**2 <= mse_best + se]
    pick = within.sort_values(["k", "loro_rmse"]).iloc[0]
    cols = list(pick["cols"])
    _, e = fit(cols)
    r2 = 1.0 - float(e @ e) / float(((y - y.mean()) ** 2).sum()) if n > 1 else 0.0
    return ResidualLaw(
        target=target or f"the {signal} residual",
        unit=unit or "1",
        terms=tuple(terms[c] for c in cols),
        coef={terms[c]: float(b) for c, b in zip(cols, pick["beta"], strict=True)},
        units=units,
        r2=r2,
        delta_bic=float(pick["bic"]) - empty_bic,
        loro_rmse=loro(cols),
        empty_rmse=float(np.sqrt(np.mean(y**2))),
        n=n,
        n_runs=len(ys),
        window=f"braking phase t_b + {start_s:g} s to t_b + {end_s:g} s or v < {min_speed_mps:g}"
        " m/s",
        subsets=table.drop(columns=["cols", "beta"]).head(12),
        selection="one-standard-error rule on the leave-one-run-out error",
    )
