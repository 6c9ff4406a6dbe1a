"""Sequentially thresholded least squares and the linear algebra of the sparse residual model.

* :func:`stlsq` - STLSQ (Brunton, Proctor & Kutz, PNAS 113 (2016) 3932-3937) on given columns,
  and :func:`stlsq_gram`, the same on a Gram matrix ``theta^T theta`` and ``theta^T y``;
* :func:`independent_columns` - the columns of a library that are neither all zero nor
  (numerically) a linear combination of earlier ones, and the aliases of the others;
* :func:`ar1_effective_n` - the effective sample size of autocorrelated errors (AR(1)).

Used by :class:`~scooter_drake.diagnosis.sindy.SparseResidualModel`. Pure numpy (no Drake).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALIAS_TOL", "ar1_effective_n", "independent_columns", "stlsq", "stlsq_gram"]

#: A column whose part orthogonal to the earlier columns is below this fraction of its norm is
#: a linear combination of them (an alias) and is dropped.
ALIAS_TOL = 1e-6


def _solve_gram(gram: np.ndarray, b: np.ndarray, n: int, alpha: float) -> np.ndarray:
    if gram.shape[0] == 0:
        return np.zeros(0)
    if alpha > 0:
        gram = gram + alpha * n * np.eye(gram.shape[0])
    return np.linalg.lstsq(gram, b, rcond=1e-12)[0]


def stlsq_gram(gram, b, n, threshold, alpha, max_iter) -> np.ndarray:
    """STLSQ on the normal equations ``gram xi = b`` of ``n`` samples (see :func:`stlsq`)."""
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
    :class:`~scooter_drake.diagnosis.sindy.SparseResidualModel`.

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
    return stlsq_gram(theta.T @ theta, theta.T @ y, len(y), threshold, alpha, max_iter)


def ar1_effective_n(e: np.ndarray) -> float:
    """``n (1 - rho_1) / (1 + rho_1)`` from the lag-1 autocorrelation ``rho_1`` of ``e``.

    ``rho_1`` is clipped to [0, 0.99] and the result to at least 2; ``n`` for a constant ``e``.
    """
    n = len(e)
    d = e - e.mean()
    den = float(d @ d)
    if den <= 0:
        return float(n)
    rho1 = float(np.clip(d[1:] @ d[:-1] / den, 0.0, 0.99))
    return max(n * (1.0 - rho1) / (1.0 + rho1), 2.0)


def independent_columns(xv: np.ndarray, names: list[str]) -> tuple[list[int], dict[str, str]]:
    """Indices of the columns kept, and the aliases of those dropped.

    A column is dropped when it is all zero (alias ``""``) or its part orthogonal to the kept
    earlier columns (Gram-Schmidt, twice) is below :data:`ALIAS_TOL` of its norm; its alias is
    then the kept columns that combine into it, joined by ``" + "``. Library order therefore
    decides which name survives.
    """
    n = xv.shape[0]
    keep: list[int] = []
    aliases: dict[str, str] = {}
    basis = np.zeros((n, 0))
    for j in range(xv.shape[1]):
        x = xv[:, j]
        norm = float(np.sqrt(x @ x))
        if norm == 0:
            aliases[names[j]] = ""
            continue
        rest = x - basis @ (basis.T @ x) if basis.shape[1] else x
        rest = rest - basis @ (basis.T @ rest) if basis.shape[1] else rest
        if float(np.sqrt(rest @ rest)) < ALIAS_TOL * norm:
            c = np.linalg.lstsq(xv[:, keep], x, rcond=None)[0]
            big = np.abs(c) * np.sqrt(np.sum(xv[:, keep] ** 2, 0)) > 1e-6 * norm
            aliases[names[j]] = " + ".join(names[keep[i]] for i in np.flatnonzero(big))
            continue
        keep.append(j)
        basis = np.column_stack([basis, rest / np.sqrt(rest @ rest)])
    return keep, aliases
