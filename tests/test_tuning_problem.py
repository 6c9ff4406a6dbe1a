"""The tuning MathematicalProgram: variables, bounds read back, float and AutoDiffXd costs."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

from scooter_drake.parameters import Parameter, ParameterSet
from scooter_drake.tuning.problem import TuningProblem


def quadratic(x: np.ndarray) -> float:
    return float(np.sum((x - np.array([1.0, 2.0])) ** 2))


def params() -> ParameterSet:
    return ParameterSet(
        [Parameter("a", "a", -1.0, 3.0, initial=0.0), Parameter("b", "b", 0.5, 4.0)]
    )


def test_program_holds_variables_bounds_and_initial_guess():
    problem = TuningProblem(params(), quadratic)
    assert problem.prog.num_vars() == 2
    assert [v.get_name() for v in problem.variables] == ["a", "b"]
    lower, upper = problem.bounds()
    np.testing.assert_array_equal(lower, [-1.0, 0.5])
    np.testing.assert_array_equal(upper, [3.0, 4.0])
    np.testing.assert_array_equal(problem.initial_guess(), [0.0, 2.25])
    assert len(problem.prog.GetAllCosts()) == 1


def test_bounds_are_read_from_the_program():
    problem = TuningProblem(params(), quadratic)
    # a caller tightens one variable in the program: the solvers must see it
    problem.prog.AddBoundingBoxConstraint(0.0, 2.0, problem.variables[0])
    lower, upper = problem.bounds()
    np.testing.assert_array_equal(lower, [0.0, 0.5])
    np.testing.assert_array_equal(upper, [2.0, 4.0])


def test_cost_accepts_floats_and_autodiff():
    problem = TuningProblem(params(), quadratic)
    evaluator = problem.cost_binding.evaluator()
    x = np.array([0.5, 3.0])
    np.testing.assert_allclose(evaluator.Eval(x), [quadratic(x)])
    y = evaluator.Eval(InitializeAutoDiff(x))
    assert isinstance(y[0], AutoDiffXd)
    assert ExtractValue(y)[0, 0] == pytest.approx(quadratic(x))
    np.testing.assert_array_equal(ExtractGradient(y), np.zeros((1, 2)))
    assert problem.evaluate(x) == pytest.approx(1.25)
    with pytest.raises(ValueError, match="shape"):
        problem.evaluate([1.0])


def test_evaluating_with_reroutes_the_program_cost():
    problem = TuningProblem(params(), quadratic)
    calls = []

    def spy(x):
        calls.append(np.array(x))
        return 7.0

    with problem.evaluating_with(spy):
        assert problem.cost_binding.evaluator().Eval(np.array([1.0, 1.0]))[0] == 7.0
    assert problem.cost_binding.evaluator().Eval(np.array([1.0, 2.0]))[0] == 0.0
    assert len(calls) == 1


def test_objective_pickles_but_not_the_problem():
    problem = TuningProblem(params(), quadratic)
    assert pickle.loads(pickle.dumps(problem.objective)) is quadratic
    with pytest.raises(TypeError, match="not picklable"):
        pickle.dumps(problem)
    with pytest.raises(TypeError, match="callable"):
        TuningProblem(params(), 3.0)
