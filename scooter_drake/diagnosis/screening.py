"""Which candidates are worth a full fit? A screen on the fit's own first points.

Forward selection in statistics screens the variables that could enter a model by a score test
at the current model (Rao 1948; the entry test of stepwise logistic regression): how much the
likelihood could improve, predicted from its slope and curvature where the candidate's
parameter is neutral, without fitting it. A candidate fit here is a BOBYQA search of one to
three parameters, each evaluation a simulation of every fitting run (25-67 s on the default rig
data for a whole-record fit, session 14), and most candidates of a library are not in the data.

The screen of a single-parameter candidate takes the three points BOBYQA evaluates first (its
interpolation set, Powell 2009: the start, which is the neutral value, and two points a quarter
and a half of the search range from it at a bound, or a quarter on either side), puts the
quadratic through them, and minimises that quadratic over the whole search range. The
predicted drop of -2 ln L is ``N (f_0 - min q)`` (f = J / N, the fit objective, over N
samples). The candidate is not fitted when that drop is below ``SCREEN_FRACTION`` of the BIC
penalty of one parameter: to enter at all (delta BIC < 0) its real optimum would have to beat
the quadratic's by a factor of 1 / SCREEN_FRACTION, and to be significant (delta BIC < -10)
by more.

The drop is counted in all N samples, as if the candidate's residual were white: the effective
number of the base model's residual would make every effect look insignificant (a 2 % grade
leaves a residual so autocorrelated that the base model's N_eff was 3.7: a screen on it
dropped the very grade that was there, session 15), and the candidate's own N_eff is not known
before it is fitted. N is the most any N_eff can be, so the drop is the largest the candidate
could show, and the threshold is ``SCREEN_FRACTION`` of ``ln N``: below it, ``N_eff x drop / N <
ln N_eff`` for any N_eff between about 2 and N (delta BIC > 0: the candidate cannot enter).

The prediction is optimistic for a smooth objective: a concave quadratic (or one whose vertex lies
beyond a bound) is minimised at the end of the range, a long extrapolation that predicts a
large drop, so such a candidate is fitted. A candidate the screen passes is fitted by the same
BOBYQA from the same start, which asks for the same three points first: they are taken from
the screen, so its result is bit-equal to a fit without the screen and costs no simulation more
(:func:`~scooter_drake.diagnosis.attribution.screen_or_fit`).

What the screen cannot see: a dip narrower than its points, on an objective far from a
quadratic. Under the other tyre law of ``tests/test_diagnosis_real.py`` (nothing injected),
the objective of rolling resistance rises through its three points (C_rr 0, 0.0075, 0.015):
screened. Fitted without the screen it stops at C_rr = 0.0014 (5 % of the range) with delta
BIC -12.4 and a held-out delta of -34.5: significant, and then rejected as implausible (below
the plausible 0.003-0.03), so the verdict is the same either way (session 15). A real effect that
small, on a model that wrong, would be missed by the screen and by the plausibility test alike.

Multi-parameter candidates (a
brake lag's dead time and time constant, three gyro biases) are always fitted: BOBYQA's first
points give no mixed curvature, and a quadratic without it is not optimistic.
"""

from __future__ import annotations

import math

import numpy as np

#: A candidate is fitted when the drop of -2 ln L that the screen predicts, in all N samples,
#: reaches this fraction of ``ln N`` (see the module docstring).
SCREEN_FRACTION = 0.5
POINTS = 3  # BOBYQA's first points for one parameter (2 k + 1)


def predicted_minimum(x, f, lower: float, upper: float) -> float:
    """The minimum over ``[lower, upper]`` of the quadratic through the three points ``(x,
    f)`` (nan when the points do not define one: repeated abscissae or a non-finite value)."""
    x, f = np.asarray(x, dtype=float), np.asarray(f, dtype=float)
    if len(x) != POINTS or not np.all(np.isfinite(f)) or len(set(x.tolist())) != POINTS:
        return math.nan
    scale = max(abs(upper - lower), 1e-300)
    u = (x - lower) / scale  # on [0, 1]: a well-conditioned fit for any unit
    c2, c1, c0 = np.polyfit(u, f, 2)
    ends = [c0, c2 + c1 + c0]  # q(0), q(1)
    if c2 > 0.0 and 0.0 < -c1 / (2.0 * c2) < 1.0:
        vertex = -c1 / (2.0 * c2)
        ends.append(c0 + vertex * (c1 + c2 * vertex))
    return float(min(min(ends), f.min()))


def predicted_drop(x, f, lower: float, upper: float, f_start: float, n: float) -> float:
    """The drop of -2 ln L from ``f_start`` to the quadratic's minimum (:func:`
    predicted_minimum`), counted in all ``n`` samples (the module docstring says why); inf when
    it is undefined (fit it)."""
    q_min = predicted_minimum(x, f, lower, upper)
    if not (math.isfinite(q_min) and math.isfinite(f_start)):
        return math.inf
    return max(n * (f_start - q_min), 0.0)


def worth_fitting(drop: float, n: float, k: int = 1) -> bool:
    """True when the predicted ``drop`` reaches :data:`SCREEN_FRACTION` of ``k ln n``."""
    return not drop < SCREEN_FRACTION * k * math.log(max(n, 1.0))
