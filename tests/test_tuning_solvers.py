"""Solvers on functions with known minima: GA + pattern search (Tables 7-8), CMA-ES, BOBYQA.

Tolerances are derived from each method's stopping rule or from the test function:

* ga-ps: the pattern search stops when the mesh falls below the step tolerance (0.01) after an
  unsuccessful exploration at mesh h = 0.0125 (unit-scaled). On a separable convex quadratic,
  an exploration fails only if neither +h nor -h improves any coordinate, i.e. every
  coordinate is within h / 2 = 0.00625 of the minimiser; the tests allow 0.01.
* cmaes, bobyqa on Rosenbrock f = (1 - x)^2 + 100 (y - x^2)^2: f >= (1 - x)^2 gives
  |x - 1| <= sqrt(f), and |y - 1| <= |y - x^2| + |x^2 - 1| <= sqrt(f) / 10 + sqrt(f) (2 + sqrt(f)),
  so bounding the final cost (1e-8) bounds the error in x.
"""

from __future__ import annotations

import numpy as np
import pytest

from scooter_drake.executors import make_executor
from scooter_drake.parameters import Parameter, ParameterSet
from scooter_drake.tuning.problem import TuningProblem
from scooter_drake.tuning.solvers import DEFAULT_OPTIONS, restarts, solve

CENTRE = np.array([1.0, -2.0, 30.0])
WIDTH = np.array([10.0, 4.0, 100.0])
SPHERE_PARAMS = ParameterSet(
    [Parameter("a", "a", -5, 5), Parameter("b", "b", -3, 1), Parameter("c", "c", 0, 100)]
)
SMALL_GA = dict(population_size=30, max_generations=10, cost_limit=None)


def sphere(x):
    """Shifted sphere in unit-scaled coordinates (minimum 0 at CENTRE, inside the bounds)."""
    return float(np.sum(((np.asarray(x) - CENTRE) / WIDTH) ** 2))


def steep_sphere(x):
    return 20.0 * sphere(x)


def constant(x):
    return 1.0


def rosenbrock(x):
    return float((1.0 - x[0]) ** 2 + 100.0 * (x[1] - x[0] ** 2) ** 2)


def flat_in_c(x):
    """Depends on a and b only: c is not identifiable."""
    return float((x[0] - 0.3) ** 2 + (x[1] - 0.7) ** 2)


def unit_error(result):
    return np.abs((result.x - CENTRE) / WIDTH)


def assert_in_bounds(problem, result):
    lower, upper = problem.bounds()
    X = result.history[problem.parameters.names].to_numpy()
    assert np.all(X >= lower) and np.all(X <= upper)


def test_ga_ps_finds_the_sphere_minimum():
    problem = TuningProblem(SPHERE_PARAMS, sphere)
    result = solve(problem, "ga-ps", seed=0, progress=False, options=SMALL_GA)
    assert np.all(unit_error(result) <= 0.01), result.message
    assert "mesh size" in result.details["ps_reason"]
    stages = result.history["stage"]
    assert (stages == "ga").sum() == result.details["ga_evaluations"]
    assert (stages == "ps").sum() == result.details["ps_evaluations"] > 0
    # elitism: the GA's best cost never gets worse from one generation to the next
    best = result.details["ga_best_per_generation"]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:], strict=False))
    assert result.cost == result.history["cost"].min() == result.history["best_so_far"].iloc[-1]
    assert result.n_objective_calls + result.n_cached == result.n_evaluations
    assert_in_bounds(problem, result)


def test_ga_ps_is_deterministic_given_the_seed():
    problem = TuningProblem(SPHERE_PARAMS, sphere)
    opts = dict(SMALL_GA, max_generations=3, ps_max_iterations=3)
    a = solve(problem, "ga-ps", seed=3, progress=False, options=opts)
    b = solve(problem, "ga-ps", seed=3, progress=False, options=opts)
    c = solve(problem, "ga-ps", seed=4, progress=False, options=opts)
    cols = SPHERE_PARAMS.names
    np.testing.assert_array_equal(a.history[cols].to_numpy(), b.history[cols].to_numpy())
    assert not np.array_equal(a.history[cols].to_numpy()[:30], c.history[cols].to_numpy()[:30])


def test_ga_ps_with_a_process_pool_equals_serial():
    problem = TuningProblem(SPHERE_PARAMS, sphere)
    opts = dict(SMALL_GA, max_generations=3, ps_max_iterations=3)
    serial = solve(problem, "ga-ps", seed=1, progress=False, options=opts)
    with make_executor(2) as ex:
        pooled = solve(problem, "ga-ps", seed=1, executor=ex, progress=False, options=opts)
    cols = [*SPHERE_PARAMS.names, "cost"]
    np.testing.assert_array_equal(serial.history[cols].to_numpy(), pooled.history[cols].to_numpy())
    assert pooled.history.loc[~pooled.history["cached"], "worker"].nunique() == 2
    # The pool computed both directions along each coordinate at once (ps_speculative): the
    # same points were asked for (above), plus the -delta steps never asked for, because the
    # +delta step improved. Serially nothing is computed ahead.
    assert serial.details["ps_speculative_evaluations"] == 0
    assert serial.n_objective_calls + serial.n_cached == serial.n_evaluations
    speculative = pooled.details["ps_speculative_evaluations"]
    assert speculative > 0
    assert pooled.n_objective_calls + pooled.n_cached == pooled.n_evaluations + speculative


def test_the_pattern_search_without_look_ahead_asks_for_the_same_points(monkeypatch):
    from scooter_drake.tuning.pymoo_algorithms import SeededPatternSearch

    trials = []  # pattern moves made with the look-ahead (their trial computed ahead)
    original = SeededPatternSearch._pattern_trial

    def counted(self):
        trial, order = original(self)
        trials.append(order is not None)
        return trial, order

    monkeypatch.setattr(SeededPatternSearch, "_pattern_trial", counted)
    problem = TuningProblem(SPHERE_PARAMS, sphere)
    opts = dict(SMALL_GA, max_generations=2, ps_max_iterations=4)
    with make_executor(2) as ex:
        ahead = solve(problem, "ga-ps", seed=2, executor=ex, progress=False, options=opts)
        plain = solve(
            problem, "ga-ps", seed=2, executor=ex, progress=False,
            options=dict(opts, ps_speculative=False),
        )  # fmt: skip
    cols = [*SPHERE_PARAMS.names, "cost", "stage"]
    assert ahead.history[cols].equals(plain.history[cols])
    assert plain.details["ps_speculative_evaluations"] == 0
    assert plain.n_objective_calls + plain.n_cached == plain.n_evaluations
    # a point computed ahead is the solver's own evaluation when it asks for it, not a cached one
    assert ahead.history["cached"].equals(plain.history["cached"])
    # the look-ahead ran: pattern moves with their trial computed ahead, and points never asked
    assert True in trials and False in trials  # (the run without look-ahead made them too)
    assert ahead.details["ps_speculative_evaluations"] > 0
    assert (
        ahead.n_objective_calls
        == plain.n_objective_calls + ahead.details["ps_speculative_evaluations"]
    )


def test_ga_stops_at_the_cost_limit():
    problem = TuningProblem(SPHERE_PARAMS, steep_sphere)  # minimum 0.0 < cost limit 0.5
    opts = dict(population_size=30, pattern_search=False)  # Table 7 cost limit 0.5
    assert DEFAULT_OPTIONS["ga-ps"]["cost_limit"] == 0.5
    result = solve(problem, "ga-ps", seed=2, progress=False, options=opts)
    best = result.details["ga_best_per_generation"]
    generations = result.details["ga_generations"]
    assert "cost limit" in result.details["ga_reason"]
    assert 0 < generations < 20
    assert best[-1] <= 0.5 and all(b > 0.5 for b in best[:-1])
    n_elite = result.details["n_elite"]
    assert n_elite == 2  # ceil(5 % of 30)
    assert result.n_evaluations <= 30 + generations * (30 - n_elite)
    assert result.cost <= 0.5 and set(result.history["stage"]) == {"ga"}


def test_ga_stall_criterion():
    problem = TuningProblem(SPHERE_PARAMS, constant)
    opts = dict(population_size=20, cost_limit=None, pattern_search=False)
    result = solve(problem, "ga-ps", seed=0, progress=False, options=opts)
    # best unchanged: the weighted change is 0 as soon as 3 changes exist (generation 4)
    assert result.details["ga_generations"] == 4
    assert "stall" in result.details["ga_reason"]
    assert result.n_evaluations == 20 + 4 * (20 - 1)


@pytest.mark.parametrize("method", ["cmaes", "bobyqa"])
def test_cmaes_and_bobyqa_find_the_rosenbrock_minimum(method):
    params = ParameterSet(
        [Parameter("x", "x", -2.0, 2.0, initial=-1.0), Parameter("y", "y", -1.0, 3.0, initial=2.0)]
    )
    problem = TuningProblem(params, rosenbrock)
    result = solve(problem, method, seed=0, progress=False)
    f = result.cost
    assert f <= 1e-8, result.message
    r = np.sqrt(f)
    assert abs(result.x[0] - 1.0) <= r
    assert abs(result.x[1] - 1.0) <= r / 10.0 + r * (2.0 + r)
    assert_in_bounds(problem, result)


@pytest.mark.parametrize("method", ["ga-ps", "cmaes", "bobyqa"])
def test_minimum_outside_the_box_lands_on_the_bound(method):
    params = ParameterSet([Parameter("a", "a", 2.0, 5.0), Parameter("b", "b", -3.0, 1.0)])
    problem = TuningProblem(params, lambda x: float((x[0] - 1.0) ** 2 + (x[1] + 2.0) ** 2))
    opts = SMALL_GA if method == "ga-ps" else None
    result = solve(problem, method, seed=0, progress=False, options=opts)
    assert result.x[0] == pytest.approx(2.0, abs=0.01 * 3.0)
    assert result.x[1] == pytest.approx(-2.0, abs=0.01 * 4.0)
    assert_in_bounds(problem, result)


def test_restarts_flag_the_flat_direction():
    params = ParameterSet([Parameter(n, n, 0.0, 1.0) for n in ("a", "b", "c")])
    problem = TuningProblem(params, flat_in_c)
    opts = dict(population_size=20, max_generations=5, cost_limit=None)
    runs = restarts(problem, "ga-ps", seeds=range(4), progress=False, options=opts)
    assert list(runs["seed"]) == [0, 1, 2, 3]
    assert {"cost", "n_evaluations", "a", "b", "c"} <= set(runs.columns)
    spread = runs.attrs["spread"]
    assert list(spread.index) == ["a", "b", "c", "cost"]
    assert list(spread["poorly_identified"]) == [False, False, True, False]
    assert spread.loc["c", "width_fraction"] > 0.1
    assert spread.loc["a", "width_fraction"] < 0.01 and spread.loc["b", "width_fraction"] < 0.01


def test_options_and_method_are_checked(capsys):
    problem = TuningProblem(SPHERE_PARAMS, sphere)
    with pytest.raises(ValueError, match="unknown option 'pop'"):
        solve(problem, "ga-ps", seed=0, options={"pop": 3})
    with pytest.raises(ValueError, match="unknown method"):
        solve(problem, "nelder-mead", seed=0)
    solve(problem, "bobyqa", seed=0, progress=True, options={"max_evaluations": 20})
    assert "best=" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["bobyqa", "cmaes"])
def test_an_error_inside_the_objective_is_raised_not_swallowed(method):
    """An exception in the objective (here on the 4th evaluation) reaches the caller: NLopt must
    not turn it into an early stop with the best point so far."""
    calls = []

    def failing(x):
        calls.append(1)
        if len(calls) == 4:
            raise IndexError("restored state of the wrong size")
        return sphere(x)

    problem = TuningProblem(SPHERE_PARAMS, failing)
    with pytest.raises(IndexError, match="wrong size"):
        solve(problem, method=method, seed=0, progress=False, options={"max_evaluations": 50})


def rough_bowl(x):
    """A bowl with its minimum at (0.3, 0.1) and a ripple of amplitude 1e-7 and period 6e-5:
    the roughness of a simulated objective, far below any resolution a fit needs."""
    return float((x[0] - 0.3) ** 2 + 4.0 * (x[1] - 0.1) ** 2 + 1e-7 * np.sin(1e5 * x[0]))


def test_bobyqa_stops_at_its_resolution():
    """With ``x_resolution`` BOBYQA ends once its last 2 n + 1 points lie within that fraction of
    each range of the best point, still within the resolution of the bowl's true minimum."""
    params = ParameterSet([Parameter("a", "a", 0.0, 1.5, 0.0), Parameter("b", "b", 0.0, 0.3, 0.0)])
    span = np.array([1.5, 0.3])
    full = solve(TuningProblem(params, rough_bowl), "bobyqa", seed=0, progress=False)
    resolved = solve(
        TuningProblem(params, rough_bowl), "bobyqa", seed=0, progress=False,
        options={"x_resolution": 1e-3},
    )  # fmt: skip
    assert "resolved" in resolved.message and "resolved" not in full.message
    assert resolved.n_evaluations < full.n_evaluations
    last = resolved.history[["a", "b"]].to_numpy()[-5:]  # 2 n + 1 = 5
    assert np.all(np.abs(last - resolved.x) / span <= 1e-3)
    # the ripple moves the minimum by < 1e-7 / 2e-6 ... far less than the resolution
    assert np.all(np.abs(resolved.x - [0.3, 0.1]) / span <= 2e-3)
