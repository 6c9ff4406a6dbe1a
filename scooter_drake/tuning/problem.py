"""The tuning problem (Eq. 3 of the paper) as a Drake ``MathematicalProgram``.

``min C(x)  subject to  lower <= x <= upper``: one continuous decision variable per parameter, a
bounding-box constraint from the parameters' bounds, and the objective added as a Python cost.

Drake calls a Python cost with ``AutoDiffXd`` arrays even for derivative-free NLopt algorithms
(measured on a prototype of this model); the cost wrapper takes the values out with
``ExtractValue`` and returns an ``AutoDiffXd`` with a zero gradient, so only derivative-free
algorithms give meaningful results.

The objective is any callable ``x -> float`` taking the physical vector ``x`` (shape ``(n,)``).
Parallel solvers send it to worker processes, so it must be picklable (a module-level function
or an instance of a module-level class, e.g. a dataclass with ``__call__``); the
``TuningProblem`` itself, which holds the Drake program, is never pickled.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Variable

from scooter_drake.parameters import ParameterSet

__all__ = ["TuningProblem"]

Objective = Callable[[np.ndarray], float]


class TuningProblem:
    """Bounded minimisation of ``objective`` over ``parameters``.

    Parameters
    ----------
    parameters : ParameterSet
        Decision vector, bounds and start point.
    objective : callable
        ``objective(x) -> float`` with ``x`` of shape ``(n,)`` in physical units; picklable for
        parallel solvers.

    Attributes
    ----------
    prog : pydrake.solvers.MathematicalProgram
        Variables, bounding box and cost; the initial guess is ``parameters.initial``.
    variables : numpy.ndarray of pydrake.symbolic.Variable
        One per parameter, named after it, in the parameter order.
    cost_binding : Binding[Cost]
        The Python cost's binding.
    """

    def __init__(self, parameters: ParameterSet, objective: Objective):
        if not isinstance(parameters, ParameterSet):
            parameters = ParameterSet(parameters)
        if not callable(objective):
            raise TypeError(f"objective must be callable, got {type(objective).__name__}")
        self.parameters = parameters
        self.objective = objective
        self._evaluator: Objective = objective
        self.prog = MathematicalProgram()
        self.variables = np.array([Variable(p.name) for p in parameters], dtype=object)
        self.prog.AddDecisionVariables(self.variables)
        lower, upper = parameters.bounds()
        self.bounding_box = self.prog.AddBoundingBoxConstraint(lower, upper, self.variables)
        self.cost_binding = self.prog.AddCost(
            self._program_cost, vars=self.variables, description="tuning objective"
        )
        self.prog.SetInitialGuess(self.variables, parameters.initial)

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return len(self.parameters)

    def __reduce__(self):
        raise TypeError(
            "TuningProblem holds a Drake MathematicalProgram and is not picklable; "
            "send problem.objective (and problem.parameters) to other processes instead"
        )

    def evaluate(self, x: Any) -> float:
        """``objective(x)`` as a float; ``x`` of shape ``(n,)``, physical units."""
        arr = np.asarray(x, dtype=float)
        if arr.shape != (self.n,):
            raise ValueError(f"x must have shape ({self.n},), got {arr.shape}")
        return float(self.objective(arr))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` read back from the program's bounding-box constraints.

        Intersects every bounding box of ``prog`` (so boxes added later by a caller are honoured);
        entries without a box are ``-inf`` / ``inf``.
        """
        lower = np.full(self.n, -np.inf)
        upper = np.full(self.n, np.inf)
        index = {
            int(i): k
            for k, i in enumerate(self.prog.FindDecisionVariableIndices(list(self.variables)))
        }
        for binding in self.prog.bounding_box_constraints():
            ev = binding.evaluator()
            idx = self.prog.FindDecisionVariableIndices(list(binding.variables()))
            for j, i in enumerate(idx):
                k = index.get(int(i))
                if k is None:
                    continue
                lower[k] = max(lower[k], float(ev.lower_bound()[j]))
                upper[k] = min(upper[k], float(ev.upper_bound()[j]))
        return lower, upper

    def initial_guess(self) -> np.ndarray:
        """The program's initial guess of the variables (``parameters.initial`` unless changed)."""
        return np.asarray(self.prog.GetInitialGuess(self.variables), dtype=float)

    # -- Drake cost ---------------------------------------------------------------------------
    def _program_cost(self, x: np.ndarray):
        """Python cost given to Drake: float in, float out; AutoDiffXd in, zero-gradient out."""
        x = np.asarray(x)
        if x.dtype == object:
            values = np.asarray(ExtractValue(x), dtype=float).reshape(-1)
            n_derivatives = max((int(v.derivatives().size) for v in x.flat), default=0)
            return AutoDiffXd(float(self._evaluator(values)), np.zeros(n_derivatives))
        return float(self._evaluator(np.asarray(x, dtype=float).reshape(-1)))

    @contextlib.contextmanager
    def evaluating_with(self, evaluator: Objective) -> Iterator[None]:
        """Within the block, the program's cost calls ``evaluator`` instead of the objective.

        Solvers use this to route Drake's calls through a recording / checkpointing evaluator.
        """
        previous = self._evaluator
        self._evaluator = evaluator
        try:
            yield
        finally:
            self._evaluator = previous
