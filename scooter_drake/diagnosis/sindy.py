"""Sparse regression of a residual on a library of candidate physical terms (SINDy-style).

The model's residual ``y`` (e.g. a longitudinal residual force, or a gyro residual) is written
as a sparse linear combination of candidate terms ``Theta(x) xi`` built from the simulated
states and inputs (:func:`~scooter_drake.diagnosis.features.feature_library`), and the sparse
``xi`` is found by sequentially thresholded least squares (STLSQ,
:mod:`scooter_drake.diagnosis.sparse_lstsq`) as in Brunton, Proctor, Kutz, *Discovering
governing equations from data by sparse identification of nonlinear dynamical systems*, PNAS 113
(2016) 3932-3937, doi:10.1073/pnas.1517384113: least squares, zero every coefficient below the
threshold, refit on the rest, repeat until the support stops changing. This module holds
:class:`SparseResidualModel` and :func:`describe` (one sentence per fitted model); the per-run
targets and :func:`~scooter_drake.diagnosis.residual_regression.describe_residuals` are in
:mod:`scooter_drake.diagnosis.residual_regression`. The pooled braking-phase law
(:mod:`scooter_drake.diagnosis.laws`) is a best-subset search, not STLSQ.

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

import math

import numpy as np
import pandas as pd

from ._signals import finite_array, require_columns
from .features import coef_unit
from .sparse_lstsq import ar1_effective_n, independent_columns, stlsq_gram

__all__ = ["SparseResidualModel", "describe"]

_PATH_COLUMNS = ["threshold", "n_terms", "terms", "rss", "aic", "bic", "cv_mse", "selected"]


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
        Feature units (from ``X.attrs["units"]`` of
        :func:`~scooter_drake.diagnosis.features.feature_library`).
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
        yv = finite_array(y, "y").ravel()
        if len(yv) != len(X):
            raise ValueError(f"X has {len(X)} rows but y has {len(yv)} values")
        xv = np.column_stack([finite_array(X[c], f"feature {c}") for c in X.columns])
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
        xi = stlsq_gram(prep["gram"], prep["b"], prep["n"], lam, self.alpha, self.max_iter)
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
            Named features (e.g. :func:`~scooter_drake.diagnosis.features.feature_library`),
            one row per sample.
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
        self.n_samples_ = len(y)

        # drop all-zero columns and columns (numerically) in the span of earlier ones
        keep, self.aliases_ = independent_columns(xv_all, names_all)
        xv = xv_all[:, keep]
        names = [names_all[j] for j in keep]
        consts = [k for k in range(len(keep)) if np.ptp(xv[:, k]) == 0]
        self._const = consts[0] if consts else None
        self.feature_names_in_ = names_all
        self._names = names

        if self.threshold is None:
            self._select_threshold(xv, y, names)
        else:
            self.threshold_ = float(self.threshold)
            self.path_ = pd.DataFrame(columns=_PATH_COLUMNS)

        beta = self._fit_scaled(xv, y, self.threshold_)
        coef = pd.Series(0.0, index=names_all, dtype=float)
        coef[names] = beta
        self.coef_ = coef
        self.active_features_ = [nm for nm, b in zip(names, beta, strict=True) if b != 0]
        self.score_ = self._r2(y, xv @ beta)
        self._bootstrap_stability(xv, y, names, names_all)
        return self

    def _threshold_path(self, xv, y, names) -> list[dict]:
        """One row per threshold of the path: support, RSS, AIC, BIC (effective n), CV MSE."""
        n = len(y)
        # full least-squares fit: effective n of its errors
        full = _solve_ls(xv, y)
        n_e = ar1_effective_n(y - xv @ full) if self.effective_n else float(n)
        cv_err = self._cv_errors(xv, y) if self.criterion == "cv" else None
        lams = self._thresholds(xv, y)
        rows = []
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
        return rows

    def _select_threshold(self, xv, y, names) -> None:
        """Set ``threshold_`` and ``path_``: the criterion's best support on the path."""
        rows = self._threshold_path(xv, y, names)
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

    def _bootstrap_stability(self, xv, y, names, names_all) -> None:
        """Set ``stability_``, ``coef_sd_``, ``stable_features_`` (moving-block bootstrap)."""
        n = len(y)
        self.stability_ = pd.Series(math.nan, index=names_all, dtype=float)
        self.coef_sd_ = pd.Series(math.nan, index=names_all, dtype=float)
        self.stable_features_ = list(self.active_features_) if self.n_bootstrap == 0 else []
        if self.n_bootstrap <= 0:
            return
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
        require_columns(X, self.active_features_, "X")
        out = np.zeros(len(X))
        for f in self.active_features_:
            out += self.coef_[f] * finite_array(X[f], f"feature {f}")
        return out

    def score(self, X: pd.DataFrame, y) -> float:
        """R^2 of the prediction on ``(X, y)``."""
        yv = finite_array(y, "y").ravel()
        yhat = self.predict(X)
        if len(yv) != len(yhat):
            raise ValueError(f"X has {len(yhat)} rows but y has {len(yv)} values")
        return self._r2(yv, yhat)


def _solve_ls(theta, y):
    return np.linalg.lstsq(theta, y, rcond=None)[0]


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
        unit = coef_unit(target_unit, u.get(f, "?"))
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
