"""The parameters' covariance from the fit objective's curvature, and the pairs the data do not
separate (scooter_drake.diagnosis.identifiability), on quadratic objectives of known Hessian:
every expected value is a hand calculation (finite differences are exact on a quadratic)."""

import math

import numpy as np
import pytest

from scooter_drake.diagnosis.identifiability import covariance, hessian, identification_notes
from scooter_drake.parameters import Parameter, ParameterSet


def _parameters(*bounds, units=("s", "s")):
    return ParameterSet(
        Parameter(
            name=f"brake_actuation.p{i}",
            path=f"effects.brake_actuation.p{i}",
            lower=lo,
            upper=hi,
            unit=units[i],
        )  # fmt: skip
        for i, (lo, hi) in enumerate(bounds)
    )


class Quadratic:
    """f(x) = (x - x*)^T A (x - x*) / 2, counting its evaluations."""

    def __init__(self, a, x_star):
        self.a, self.x_star, self.calls = np.asarray(a, float), np.asarray(x_star, float), 0

    def __call__(self, x):
        self.calls += 1
        d = np.asarray(x, float) - self.x_star
        return 0.5 * float(d @ self.a @ d)


def test_a_traded_pair_gets_its_marginal_deviation_and_is_named_with_its_sum():
    # A = [[1, .95], [.95, 1]]: C = 2 A^-1 / n_eff with n_eff = 2 is A^-1 =
    # [[1, -.95], [-.95, 1]] / (1 - .95^2): sd = sqrt(1 / .0975) = 3.2026 (conditional: 1),
    # correlation -0.95, var(p0 + p1) = (2 - 1.9) / .0975 = 1.0256
    f = Quadratic([[1.0, 0.95], [0.95, 1.0]], [3.0, 4.0])
    params = _parameters((0.0, 20.0), (0.0, 20.0))
    h = hessian(f, params, f.x_star, 0.0)
    assert f.calls == 5  # two per axis, one corner
    np.testing.assert_allclose(h, f.a, rtol=1e-9)
    sd, c = covariance(h, n_eff=2.0)
    np.testing.assert_allclose(sd, [math.sqrt(1 / 0.0975)] * 2, rtol=1e-9)
    assert c[0, 1] / (sd[0] * sd[1]) == pytest.approx(-0.95, rel=1e-9)
    (note,) = identification_notes("brake_actuation", params.names, ["s", "s"], f.x_star, c)
    assert "p0 and p1 are not separately identified" in note
    assert "correlation -0.95" in note
    assert f"p0 + p1 = 7 +/- {math.sqrt(0.1 / 0.0975):.2g} s" in note


def test_one_parameter_is_the_familiar_curvature_even_at_a_bound():
    # f = c (x - x*)^2 / 2: sd = sqrt(2 / (n_eff c)) = sqrt(2 / (100 * 8)) = 0.05
    for x_star in (0.3, 0.0):  # inside; at the lower bound (one-sided differences)
        f = Quadratic([[8.0]], [x_star])
        params = _parameters((0.0, 1.0), units=("m^2",))
        h = hessian(f, params, f.x_star, 0.0)
        assert f.calls == 2
        sd, c = covariance(h, n_eff=100.0)
        assert sd[0] == pytest.approx(0.05, rel=1e-9)
        assert identification_notes("aero_drag", params.names, ["m^2"], f.x_star, c) == []


def test_a_weak_correlation_is_not_named_and_other_units_get_no_combination():
    params = _parameters((0.0, 20.0), (0.0, 20.0), units=("s", "1"))
    weak = Quadratic([[1.0, 0.5], [0.5, 1.0]], [3.0, 4.0])  # C's correlation -0.5
    _, c = covariance(hessian(weak, params, weak.x_star, 0.0), 2.0)
    assert identification_notes("e", params.names, ["s", "1"], weak.x_star, c) == []
    moving = Quadratic([[1.0, -0.95], [-0.95, 1.0]], [3.0, 4.0])  # C's correlation +0.95
    _, c = covariance(hessian(moving, params, moving.x_star, 0.0), 2.0)
    (note,) = identification_notes("e", params.names, ["s", "1"], moving.x_star, c)
    assert "correlation +0.95" in note and "their" not in note
    (same,) = identification_notes("e", params.names, ["s", "s"], moving.x_star, c)
    assert "their difference p0 - p1 = -1" in same


def test_a_saddle_gives_no_covariance_and_the_conditional_deviations():
    # not a minimum: no Laplace covariance; each axis alone: sqrt(2 / (n_eff h_ii)) = 1
    f = Quadratic([[1.0, 2.0], [2.0, 1.0]], [3.0, 4.0])
    params = _parameters((0.0, 20.0), (0.0, 20.0))
    sd, c = covariance(hessian(f, params, f.x_star, 0.0), n_eff=2.0)
    assert c is None
    np.testing.assert_allclose(sd, [1.0, 1.0], rtol=1e-9)


def test_the_report_notes_the_chosen_effects_unseparated_pair():
    from types import SimpleNamespace

    from scooter_drake.diagnosis.attribution import CandidateResult
    from scooter_drake.diagnosis.report import _identification_notes

    c = np.array([[1.0, -0.99], [-0.99, 1.0]]) * 1e-4  # sd 10 ms each, correlation -0.99
    result = CandidateResult(
        name="brake_actuation", x=np.array([0.01, 0.1]),
        names=["brake_actuation.dead_time_s", "brake_actuation.time_constant_s"],
        units=["s", "s"], fit=None, held_out=None, evaluations=0, wall_time_s=0.0,
        uncertainty=np.sqrt(np.diag(c)), covariance=c,
    )  # fmt: skip
    (note,) = _identification_notes(SimpleNamespace(joint=result), ("brake_actuation",))
    # var(sum) = 2e-4 (1 - 0.99) = 2e-6: +/- 0.0014 s
    assert note.startswith("brake_actuation: dead_time_s and time_constant_s")
    assert "dead_time_s + time_constant_s = 0.11 +/- 0.0014 s" in note
    assert _identification_notes(SimpleNamespace(joint=result), ()) == []
