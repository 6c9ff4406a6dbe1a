"""The pymoo side of the ``"ga-ps"`` method: MATLAB-like GA operators and stopping rules,
a seeded Hooke-Jeeves pattern search, and the GA-then-pattern-search run itself.

Imported by :mod:`scooter_drake.tuning.solvers` only when ``"ga-ps"`` runs, so that pymoo is
needed by that method alone. The MATLAB settings reproduced here (Tables 7 and 8 of the paper)
are described in the docstring of :mod:`scooter_drake.tuning.solvers`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.algorithms.soo.nonconvex.pattern import (
    PatternSearch,
    calc_sign,
    exploration_move,
    pattern_move,
    step_along_axis,
)
from pymoo.core.crossover import Crossover
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.core.replacement import is_better
from pymoo.core.selection import Selection
from pymoo.core.survival import Survival
from pymoo.core.termination import Termination
from pymoo.operators.mutation.nom import NoMutation
from pymoo.operators.repair.bounds_repair import repair_random_init
from pymoo.operators.sampling.rnd import FloatRandomSampling

from scooter_drake.tuning.checkpoint import BatchEvaluator

if TYPE_CHECKING:
    from scooter_drake.tuning.solvers import _Scaling

__all__ = [
    "UnitBatchProblem",
    "StochasticUniformRankSelection",
    "ScatteredCrossoverOrGaussianMutation",
    "EliteSurvival",
    "SeededPatternSearch",
    "GATermination",
    "PSTermination",
    "solve_ga_ps",
]


class UnitBatchProblem(Problem):
    """The tuning problem in the unit box; a whole population is one executor batch."""

    def __init__(self, scaling: _Scaling, evaluator: BatchEvaluator, stage: str):
        super().__init__(n_var=len(scaling.lower), n_obj=1, xl=0.0, xu=1.0)
        self.scaling = scaling
        self.evaluator = evaluator
        self.stage = stage

    def _evaluate(self, X, out, *args, **kwargs):
        x = self.scaling.to_x(np.atleast_2d(X))
        out["F"] = self.evaluator.evaluate(x, stage=self.stage).reshape(-1, 1)

    def prefetch(self, X) -> None:
        """Compute the unit-box points ``X`` ahead (:meth:`BatchEvaluator.prefetch`)."""
        self.evaluator.prefetch(self.scaling.to_x(np.atleast_2d(X)))


class StochasticUniformRankSelection(Selection):
    """MATLAB ``selectionstochunif`` on ``fitscalingrank`` expectations, then shuffled."""

    def _do(self, problem, pop, n_select, n_parents, random_state=None, **kwargs):
        F = pop.get("F")[:, 0]
        n_pop = len(F)
        order = np.argsort(F, kind="stable")
        score = np.empty(n_pop)
        score[order] = 1.0 / np.sqrt(np.arange(1, n_pop + 1))
        wheel = np.cumsum(score / score.sum())
        wheel[-1] = 1.0
        n = n_select * n_parents
        step = 1.0 / n
        positions = random_state.random() * step + step * np.arange(n)
        chosen = np.searchsorted(wheel, positions, side="left")
        chosen = np.minimum(chosen, n_pop - 1)
        random_state.shuffle(chosen)
        return chosen.reshape(n_select, n_parents)


class ScatteredCrossoverOrGaussianMutation(Crossover):
    """One child per mating: scattered crossover for a ``crossover_fraction`` of the
    matings, gaussian mutation of the first parent for the rest (MATLAB's split of the
    non-elite children)."""

    def __init__(self, crossover_fraction, scale, shrink, max_generations):
        super().__init__(2, 1, prob=1.0)
        self.crossover_fraction = float(crossover_fraction)
        self.scale = float(scale)
        self.shrink = float(shrink)
        self.max_generations = int(max_generations)

    def _do(self, problem, X, *args, random_state=None, algorithm=None, **kwargs):
        _, n_matings, n_var = X.shape
        n_cross = int(round(self.crossover_fraction * n_matings))
        child = np.empty((1, n_matings, n_var))
        mask = random_state.random((n_cross, n_var)) < 0.5
        child[0, :n_cross] = np.where(mask, X[0, :n_cross], X[1, :n_cross])
        if n_cross < n_matings:
            generation = 0 if algorithm is None else max(int(algorithm.n_gen) - 1, 0)
            frac = max(1.0 - self.shrink * generation / max(self.max_generations, 1), 0.0)
            sigma = self.scale * frac * (problem.xu - problem.xl)
            parents = X[0, n_cross:]
            mutated = parents + sigma * random_state.standard_normal(parents.shape)
            child[0, n_cross:] = repair_random_init(
                mutated, parents, problem.xl, problem.xu, random_state=random_state
            )
        return child


class EliteSurvival(Survival):
    """Generational replacement with ``n_elite`` parents kept (MATLAB ``EliteCount``)."""

    def __init__(self, n_elite: int):
        super().__init__(filter_infeasible=False)
        self.n_elite = int(n_elite)

    def _do(self, problem, pop, n_survive=None, algorithm=None, **kwargs):
        n_parents = 0
        if algorithm is not None and algorithm.pop is not None:
            n_parents = len(algorithm.pop)
        F = pop.get("F")[:, 0]
        parents = np.arange(n_parents)
        children = np.arange(n_parents, len(pop))
        if len(children) == 0:  # initial population
            return pop[np.argsort(F, kind="stable")[:n_survive]]
        parent_order = parents[np.argsort(F[parents], kind="stable")]
        child_order = children[np.argsort(F[children], kind="stable")]
        n_child = min(len(child_order), n_survive - self.n_elite)
        keep = list(parent_order[: self.n_elite]) + list(child_order[:n_child])
        # Too few (unique) children: fill with the next-best parents.
        keep += list(parent_order[self.n_elite : self.n_elite + n_survive - len(keep)])
        keep = np.array(keep, dtype=int)
        return pop[keep[np.argsort(F[keep], kind="stable")]]


class SeededPatternSearch(PatternSearch):
    """pymoo 0.6.2's Hooke-Jeeves with the exploration order drawn from the seeded
    ``self.random_state`` (pymoo calls ``exploration_move`` without it, so the order of the
    coordinates, hence the sequence of points, changes from run to run)."""

    def __init__(self, *args, speculative: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self.speculative = speculative

    def _explore(self, center, order=None):
        if not self.speculative:
            return exploration_move(
                self.problem, center, self._sign, self._delta, self._rho,
                random_state=self.random_state,
            )  # fmt: skip
        if order is None:
            order = self.random_state.permutation(self.problem.n_var)
        return speculative_exploration_move(
            self.problem, center, self._sign, self._delta, self._rho, order
        )

    def _pattern_trial(self):
        """The pattern move's trial point, and the coordinate order of the exploration around it
        (None: drawn by the exploration). Speculative: the order is drawn now (nothing draws from
        the random state in between, so the sequence is unchanged), and the trial goes to the
        executor with the exploration's first step from it, which is asked for whatever the trial
        gives: the two in one batch."""
        trial = pattern_move(self.problem, self._center, self._direction, self.step_size)
        self._sign = calc_sign(self._direction)
        if not self.speculative:
            return trial, None
        order = self.random_state.permutation(self.problem.n_var)
        first = step_along_axis(
            self.problem, trial.X, self._sign[order[0]] * self._rho * self._delta, order[0]
        )
        self.problem.prefetch(np.vstack([trial.X, first.X]))
        return trial, order

    def _next(self):
        has_improved = is_better(self._explr, self._center)
        if not has_improved:
            self.n_not_improved += 1
            self._rho = self.init_rho**self.n_not_improved
            self._explr = yield from self._explore(self._center)
        else:
            self._direction = self._explr.X - self._center.X
            self._center = self._explr
            trial, order = self._pattern_trial()
            self._trial = yield trial
            self._explr = yield from self._explore(self._trial, order)
        self.pop = Population.create(self._center, self._explr)


def speculative_exploration_move(problem, center, sign, delta, rho, order):
    """pymoo 0.6.2's ``exploration_move`` (the same points, in the same order, the same
    decisions) with both directions along each coordinate computed at once: before the step
    +delta is asked for, the steps +delta and -delta from the same centre go to the executor as
    one batch (``problem.prefetch``), so that with two workers the -delta step, asked
    for when +delta does not improve (the usual case near the optimum), costs no wall time.
    Written here because pymoo's function evaluates one point at a time and has no hook for a
    look-ahead. ``order``: the coordinates' order (pymoo draws it from the random state first).
    """
    for k in order:
        step = sign[k] * rho * delta
        trials = [step_along_axis(problem, center.X, s * step, k) for s in (1.0, -1.0)]
        problem.prefetch(np.vstack([trial.X for trial in trials]))
        explored = yield trials[0]
        if is_better(explored, center, eps=0.0):
            center = explored
            continue
        explored = yield trials[1]  # the -delta step from the same (unchanged) centre
        if is_better(explored, center, eps=0.0):
            center = explored
    return center


class GATermination(Termination):
    """Max generations, cost limit and MATLAB-style stall criterion."""

    def __init__(self, max_generations, max_stall_generations, tolerance, cost_limit):
        super().__init__()
        self.max_generations = int(max_generations)
        self.stall = int(max_stall_generations)
        self.tolerance = float(tolerance)
        self.cost_limit = None if cost_limit is None else float(cost_limit)
        self.best: list[float] = []
        self.reason = ""
        self.generation = 0

    def _update(self, algorithm):
        generation = int(algorithm.n_iter) - 1  # 0 = initial population
        best = float(algorithm.opt[0].F[0])
        del self.best[generation:]
        self.best.append(best)
        self.generation = generation
        if self.cost_limit is not None and best <= self.cost_limit:
            self.reason = f"best cost {best:.6g} <= cost limit {self.cost_limit:g}"
            return 1.0
        if generation >= self.max_generations:
            self.reason = f"maximum number of generations ({self.max_generations}) reached"
            return 1.0
        w = self.stall
        if w > 0 and generation > w:
            b = self.best[generation - w : generation + 1]
            change = (
                sum(
                    0.5 ** (w - i) * abs(b[i] - b[i - 1]) / (abs(b[i - 1]) + 1.0)
                    for i in range(1, w + 1)
                )
                / w
            )
            if change <= self.tolerance:
                self.reason = (
                    f"stall: weighted mean relative change of the best cost over {w} "
                    f"generations {change:.3g} <= {self.tolerance:g}"
                )
                return 1.0
        return generation / max(self.max_generations, 1)


class PSTermination(Termination):
    """MATLAB patternsearch stopping rules on pymoo's Hooke-Jeeves state."""

    def __init__(self, max_iterations, ftol, step_tol, mesh_tol, initial_mesh, contraction):
        super().__init__()
        self.max_iterations = int(max_iterations)
        self.ftol = float(ftol)
        self.step_tol = float(step_tol)
        self.mesh_tol = float(mesh_tol)
        self.initial_mesh = float(initial_mesh)
        self.contraction = float(contraction)
        self.previous: tuple[np.ndarray, float] | None = None
        self.reason = ""
        self.iteration = 0
        self.mesh = float(initial_mesh)

    def _update(self, algorithm):
        iteration = int(algorithm.n_iter) - 1  # 0 = start point
        self.iteration = iteration
        x = np.array(algorithm.opt[0].X, dtype=float)
        f = float(algorithm.opt[0].F[0])
        if iteration == 0:
            self.previous = (x, f)
            return 0.0
        # Mesh for the next iteration: pymoo contracts at the start of the iteration that
        # follows an unsuccessful exploration; MATLAB checks the contracted mesh right away.
        failed = not is_better(algorithm._explr, algorithm._center)
        n_fail = algorithm.n_not_improved + (1 if failed else 0)
        self.mesh = self.initial_mesh * self.contraction ** max(n_fail - 1, 0)
        x_prev, f_prev = self.previous
        self.previous = (x, f)
        step = float(np.linalg.norm(x - x_prev))
        df = abs(f - f_prev)
        if self.mesh < self.mesh_tol:
            self.reason = f"mesh size {self.mesh:.3g} < mesh tolerance {self.mesh_tol:g}"
        elif step < self.step_tol and self.mesh < self.step_tol:
            self.reason = (
                f"step {step:.3g} and mesh size {self.mesh:.3g} < step tolerance {self.step_tol:g}"
            )
        elif df < self.ftol and self.mesh < self.step_tol:
            self.reason = (
                f"cost change {df:.3g} < function tolerance {self.ftol:g} and mesh size "
                f"{self.mesh:.3g} < step tolerance {self.step_tol:g}"
            )
        elif iteration >= self.max_iterations:
            self.reason = f"maximum number of iterations ({self.max_iterations}) reached"
        else:
            return iteration / max(self.max_iterations, 1)
        return 1.0


def _run_pymoo(algorithm, problem, termination, seed: int):
    algorithm.setup(problem, termination=termination, seed=seed, verbose=False)
    while algorithm.has_next():
        algorithm.next()
    return algorithm


def _run_ga(
    scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts: dict[str, Any]
) -> tuple[Any, str, dict[str, Any]]:
    """The GA stage: its best individual, stop message and details."""
    pop_size = int(opts["population_size"])
    if pop_size < 2:
        raise ValueError(f"population_size must be >= 2, got {pop_size}")
    n_elite = min(int(math.ceil(opts["elite_fraction"] * pop_size)), pop_size - 1)
    ga = GA(
        pop_size=pop_size,
        n_offsprings=pop_size - n_elite,
        sampling=FloatRandomSampling(),
        selection=StochasticUniformRankSelection(),
        crossover=ScatteredCrossoverOrGaussianMutation(
            opts["crossover_fraction"],
            opts["mutation_scale"],
            opts["mutation_shrink"],
            opts["max_generations"],
        ),
        mutation=NoMutation(),
        survival=EliteSurvival(n_elite),
        eliminate_duplicates=True,
    )
    termination = GATermination(
        opts["max_generations"],
        opts["max_stall_generations"],
        opts["function_tolerance"],
        opts["cost_limit"],
    )
    _run_pymoo(ga, UnitBatchProblem(scaling, evaluator, "ga"), termination, seed)
    best = ga.opt[0]
    details: dict[str, Any] = {
        "ga_generations": termination.generation,
        "ga_best_per_generation": list(termination.best),
        "ga_reason": termination.reason,
        "n_elite": n_elite,
        "ga_best_cost": float(best.F[0]),
        "ga_evaluations": evaluator.n_evaluations,
    }
    message = f"GA stopped after {termination.generation} generations: {termination.reason}"
    return best, message, details


def _run_pattern_search(
    best, scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts: dict[str, Any]
) -> tuple[str, dict[str, Any]]:
    """The pattern-search stage from the GA's ``best`` individual: stop message and details."""
    contraction = float(opts["ps_contraction"])
    x0 = Population.new("X", np.atleast_2d(best.X), "F", np.atleast_2d(best.F))
    for ind in x0:
        ind.evaluated = {"F", "G", "H"}
    ps = SeededPatternSearch(
        x0=x0,
        init_delta=float(opts["ps_initial_mesh"]) / contraction,
        init_rho=contraction,
        speculative=bool(opts["ps_speculative"]),
    )
    termination = PSTermination(
        opts["ps_max_iterations"],
        opts["ps_function_tolerance"],
        opts["ps_step_tolerance"],
        opts["ps_mesh_tolerance"],
        opts["ps_initial_mesh"],
        contraction,
    )
    n_before = evaluator.n_evaluations
    _run_pymoo(ps, UnitBatchProblem(scaling, evaluator, "ps"), termination, seed)
    details = {
        "ps_iterations": termination.iteration,
        "ps_reason": termination.reason,
        "ps_final_mesh": termination.mesh,
        "ps_evaluations": evaluator.n_evaluations - n_before,
        "ps_speculative_evaluations": evaluator.n_speculative,
    }
    message = f"PS stopped after {termination.iteration} iterations: {termination.reason}"
    return message, details


def solve_ga_ps(
    scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts: dict[str, Any]
) -> tuple[str, dict[str, Any]]:
    """The ``"ga-ps"`` method: GA, then (``opts["pattern_search"]``) a pattern search from the
    GA best. Returns the stop message and the details of :class:`TuningResult`."""
    best, message, details = _run_ga(scaling, evaluator, seed, opts)
    if not opts["pattern_search"]:
        return message, details
    ps_message, ps_details = _run_pattern_search(best, scaling, evaluator, seed, opts)
    details.update(ps_details)
    return f"{message}; {ps_message}", details
