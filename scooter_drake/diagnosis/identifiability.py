"""How well the data fix a fitted candidate's parameters: their covariance, and the pairs the
data cannot tell apart.

Near the optimum x* the fit objective f = J / N is a quadratic, f ~ f* + (x - x*)^T H (x - x*)
/ 2, and -2 ln L = N_eff f rises by 1 at one standard deviation, so the covariance of the
parameters is ``C = 2 H^-1 / N_eff`` (the Laplace approximation; Bates & Watts, *Nonlinear
Regression Analysis*, 1988, ch. 2). H is taken by finite differences of f: the diagonal from
three points along each axis, each mixed term from one more point at a corner. (Written here,
not ``scipy.differentiate.hessian``: that one refines its step adaptively, with dozens of
evaluations per entry, and each evaluation here is a simulation of every fitting run.)

The parameter's standard deviation is the *marginal* one, sqrt(C_ii): the other parameters free
to move with it. Before session 13 it was ``sqrt(2 / (N_eff H_ii))``, the curvature along one
axis with the others held at their optimum, which is the conditional deviation and too small
by ``sqrt(1 - R_i^2)`` when the parameters trade against each other. A brake lag's dead time
and time constant do (a step response's mean delay is their sum): under the compliant-lumbar
rider truth (40 + 80 ms injected) the fit gave 9.7 +/- 2.4 ms, twelve of its stated deviations
from the truth, a confident split that the data did not hold.

A pair whose correlation is beyond :data:`CORRELATION_LIMIT` is named (:func:`identification_notes`)
with the combination the data do fix: their sum when they trade against each other (a negative
correlation, in the same unit), their difference when they move together.
"""

from __future__ import annotations

import math

import numpy as np

#: |correlation| beyond which two fitted parameters are reported as not separately identified:
#: a variance inflation 1 / (1 - r^2) of 5, the marginal deviation 2.3 x the conditional one.
CORRELATION_LIMIT = 0.9
STEP_FRACTION = 0.05  # finite-difference step, a fraction of each parameter's search range


def _steps(parameters, x) -> tuple:
    """(minus, plus) steps along each axis within the bounds (either may be 0 at a bound)."""
    minus, plus = np.zeros(len(x)), np.zeros(len(x))
    for i, p in enumerate(parameters):
        h = STEP_FRACTION * (p.upper - p.lower)
        minus[i] = x[i] - max(p.lower, x[i] - h)
        plus[i] = min(p.upper, x[i] + h) - x[i]
    return minus, plus


def _axis(objective, x, i, f0, a, b) -> tuple:
    """(curvature d2f/dx_i^2, signed step s_i, f at x + s_i e_i) from points at x - a, x + b
    along axis i (the three-point formula for uneven spacing; with one step zero, at a bound, a
    one-sided second difference from points at half the step and the step)."""
    tiny = 1e-12 * max(a + b, 1.0)
    if a > tiny and b > tiny:
        xl, xh = x.copy(), x.copy()
        xl[i], xh[i] = x[i] - a, x[i] + b
        fl, fh = objective(xl), objective(xh)
        return 2.0 * (fl * b + fh * a - f0 * (a + b)) / (a * b * (a + b)), b, fh
    s = b if b > tiny else -a
    if abs(s) <= tiny:
        return math.nan, 0.0, math.nan
    x1, x2 = x.copy(), x.copy()
    x1[i], x2[i] = x[i] + s / 2.0, x[i] + s
    f1, f2 = objective(x1), objective(x2)
    return (f2 - 2.0 * f1 + f0) / (s / 2.0) ** 2, s, f2


def hessian(objective, parameters, x, f0) -> np.ndarray:
    """Finite-difference Hessian of ``objective`` at ``x`` (``f0 = objective(x)``), steps of
    :data:`STEP_FRACTION` of each parameter's range kept within its bounds; nan where an axis
    has no room. k (k + 1) / 2 + k evaluations for k parameters (2 for one)."""
    x = np.asarray(x, dtype=float)
    k = len(x)
    minus, plus = _steps(parameters, x)
    h = np.full((k, k), np.nan)
    signed, along = np.zeros(k), np.zeros(k)
    for i in range(k):
        h[i, i], signed[i], along[i] = _axis(objective, x, i, f0, minus[i], plus[i])
    for i in range(k):
        for j in range(i + 1, k):
            if signed[i] and signed[j]:
                corner = x.copy()
                corner[i] += signed[i]
                corner[j] += signed[j]
                mixed = objective(corner) - along[i] - along[j] + f0
                h[i, j] = h[j, i] = mixed / (signed[i] * signed[j])
    return h


def covariance(h: np.ndarray, n_eff: float) -> tuple:
    """(standard deviations, covariance or None) from the Hessian ``h`` of f = J / N.

    The covariance ``2 h^-1 / n_eff`` when ``h`` is finite and positive definite, and its
    marginal deviations; else no covariance, and each parameter's conditional deviation
    ``sqrt(2 / (n_eff h_ii))`` where its curvature is positive (nan where not: unknown).
    """
    k = len(h)
    diagonal = np.diag(h)
    conditional = np.full(k, np.nan)
    positive = np.isfinite(diagonal) & (diagonal > 0)
    conditional[positive] = np.sqrt(2.0 / (n_eff * diagonal[positive]))
    if not np.all(np.isfinite(h)):
        return conditional, None
    try:
        np.linalg.cholesky(h)
    except np.linalg.LinAlgError:
        return conditional, None
    c = 2.0 * np.linalg.inv(h) / n_eff
    c = 0.5 * (c + c.T)
    return np.sqrt(np.diag(c)), c


def identification_notes(effect: str, names, units, x, c) -> list[str]:
    """One note per pair of ``effect``'s parameters whose correlation in the covariance ``c``
    is beyond :data:`CORRELATION_LIMIT`: the data fix only a combination of them (stated
    with its deviation when the two share a unit)."""
    if c is None:
        return []
    notes = []
    sd = np.sqrt(np.diag(c))
    short = [n.split(".", 1)[-1] for n in names]
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            r = c[i, j] / (sd[i] * sd[j])
            if abs(r) < CORRELATION_LIMIT:
                continue
            note = (
                f"{effect}: {short[i]} and {short[j]} are not separately identified by these "
                f"data (correlation {r:+.2f}; {short[i]} = {x[i]:.4g} +/- {sd[i]:.2g} "
                f"{units[i]}, {short[j]} = {x[j]:.4g} +/- {sd[j]:.2g} {units[j]})"
            )
            if units[i] == units[j]:
                sign = 1.0 if r < 0 else -1.0
                value = x[i] + sign * x[j]
                spread = math.sqrt(max(c[i, i] + c[j, j] + 2.0 * sign * c[i, j], 0.0))
                kind, op = ("sum", "+") if r < 0 else ("difference", "-")
                note += (
                    f"; their {kind} {short[i]} {op} {short[j]} = {value:.4g} +/- "
                    f"{spread:.2g} {units[i]} is"
                )
            notes.append(note)
    return notes
