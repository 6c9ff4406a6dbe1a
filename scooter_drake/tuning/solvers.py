"""Solvers of the tuning problem: the paper's GA + pattern search, CMA-ES, and Drake's BOBYQA.

``solve(problem, method, seed=...)`` minimises a
:class:`~scooter_drake.tuning.problem.TuningProblem` within the bounds held by its
``MathematicalProgram``. Every method works in the unit box ``u = (x - lower) / (upper - lower)``
except BOBYQA, which runs on the program itself.

``"ga-ps"`` (section 3.2 and Appendix C of Vella, Digo, Vigliani, Multibody Syst Dyn 2026): a
genetic algorithm with the MATLAB ``ga`` settings of Table 7, then a pattern search from the GA
best with the ``patternsearch`` settings of Table 8, both with pymoo:

* population 120, uniform random in the bounds; each generation's population is one batch for
  the executor (a vectorised pymoo ``Problem``);
* elite 5 %: pymoo's GA has no elite count, and its default survival keeps the best of parents
  and offspring together (a (mu + lambda) scheme, far more elitist than MATLAB). Here a survival
  class reproduces MATLAB's generational replacement: the ``ceil(0.05 * 120) = 6`` best parents
  survive unchanged and the other 114 places go to children;
* crossover fraction 0.8: of the 114 children, ``round(0.8 * 114) = 91`` come from scattered
  (uniform) crossover of two parents (MATLAB's default ``crossoverscattered``) and 23 from
  gaussian mutation of one parent only (MATLAB's ``mutationgaussian``: standard deviation
  ``scale * (1 - shrink * k / max_generations)`` times the bound range at generation ``k``,
  defaults ``scale = shrink = 1``); out-of-bounds values are redrawn between the parent and the
  bound (pymoo's ``repair_random_init``);
* parents are chosen by stochastic uniform selection on rank-scaled fitness (MATLAB defaults
  ``selectionstochunif``, ``fitscalingrank``: expectation proportional to ``1 / sqrt(rank)``);
* stopping: 20 generations; cost limit 0.5 (stop when the best cost ``<= 0.5``); stall: over
  the last 3 generations, the weighted mean of the relative change of the best cost,
  ``sum_i 0.5^(3-i) |b_i - b_(i-1)| / (|b_(i-1)| + 1) / 3 <= 0.001`` (the form MATLAB's ``ga``
  uses, the most recent change weighted most);
* pattern search: pymoo's ``PatternSearch`` (Hooke-Jeeves: coordinate exploration and pattern
  moves, evaluated one point at a time) from the GA best, initial mesh 0.2 in unit-scaled
  variables, contraction 0.5 after an unsuccessful exploration (pymoo never expands the mesh,
  MATLAB's GPS doubles it after a success); stop when the mesh is below 0.001, when the step
  and the mesh are both below 0.01, when the cost change and the mesh are below 0.001 and 0.01,
  or after 20 iterations (MATLAB ``patternsearch``'s MeshTolerance, StepTolerance,
  FunctionTolerance, MaxIterations).

``"cmaes"``: ``cma.CMAEvolutionStrategy`` in the unit box with bounds ``[0, 1]``, default
population, each population one batch for the executor.

``"bobyqa"``: Drake's ``NloptSolver`` with ``LN_BOBYQA`` on ``problem.prog`` (derivative-free;
the program's Python cost returns a zero gradient), one evaluation at a time.

Every evaluation passes through a :class:`~scooter_drake.tuning.checkpoint.BatchEvaluator`: a
point is computed once per run (repeats are answered from memory), optionally checkpointed to an
append-only log that a rerun with the same seed replays, and recorded in the history.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from scooter_drake.executors import Executor
from scooter_drake.tuning.checkpoint import BatchEvaluator, EvaluationLog
from scooter_drake.tuning.problem import TuningProblem

__all__ = [
    "METHODS",
    "DEFAULT_OPTIONS",
    "TuningResult",
    "solve",
    "restarts",
    "restart_spread",
]

METHODS = ("ga-ps", "cmaes", "bobyqa")

#: Defaults of each method; ``solve(..., options=...)`` overrides any subset.
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "ga-ps": {
        # Table 7 (GA)
        "population_size": 120,
        "elite_fraction": 0.05,
        "crossover_fraction": 0.8,
        "mutation_scale": 1.0,
        "mutation_shrink": 1.0,
        "max_generations": 20,
        "max_stall_generations": 3,
        "function_tolerance": 1e-3,
        "cost_limit": 0.5,
        # Table 8 (PS)
        "pattern_search": True,
        "ps_initial_mesh": 0.2,
        "ps_contraction": 0.5,
        "ps_function_tolerance": 1e-3,
        "ps_step_tolerance": 0.01,
        "ps_mesh_tolerance": 1e-3,
        "ps_max_iterations": 20,
        "penalty": 1e12,
    },
    "cmaes": {
        "popsize": None,  # cma default 4 + floor(3 ln n)
        "sigma0": 0.3,  # unit-box coordinates
        "max_evaluations": 2000,
        "tolfun": 1e-6,
        "tolx": 1e-5,
        "cost_limit": None,
        "penalty": 1e12,
    },
    "bobyqa": {
        "max_evaluations": 500,
        "x_relative_tolerance": 1e-6,
        "penalty": 1e12,
    },
}


@dataclass
class TuningResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    x : numpy.ndarray
        Best point found (physical units), shape ``(n,)``.
    cost : float
        Its cost.
    n_evaluations : int
        Points requested by the solver (history rows), cached ones included.
    history : pandas.DataFrame
        One row per requested point: ``evaluation, stage, cost, best_so_far, cached,
        wall_time_s, worker`` and one column per parameter.
    wall_time_s : float
        Run time [s].
    method : str
    seed : int
    message : str
        Why each stage stopped.
    names : list of str
        Parameter names, the order of ``x``.
    n_objective_calls : int
        Points actually computed by the objective in this run (not from memory or the log).
    n_cached : int
        Points answered from memory or the checkpoint log.
    details : dict
        Method-specific information (generations, iterations, solver status...).
    """

    x: np.ndarray
    cost: float
    n_evaluations: int
    history: pd.DataFrame
    wall_time_s: float
    method: str
    seed: int
    message: str
    names: list[str] = field(default_factory=list)
    n_objective_calls: int = 0
    n_cached: int = 0
    details: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, float]:
        """``{parameter name: value}`` of ``x``."""
        return {n: float(v) for n, v in zip(self.names, self.x, strict=True)}


class _Scaling:
    """Affine map between the program's box and the unit box."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError(
                "every variable needs finite bounds in the program's bounding boxes, got "
                f"lower={lower}, upper={upper}"
            )
        if np.any(upper <= lower):
            raise ValueError(f"empty or degenerate bounds: lower={lower}, upper={upper}")
        self.lower = lower
        self.upper = upper

    def to_x(self, u: np.ndarray) -> np.ndarray:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        return np.clip(self.lower + u * (self.upper - self.lower), self.lower, self.upper)

    def to_u(self, x: np.ndarray) -> np.ndarray:
        return np.clip((np.asarray(x, dtype=float) - self.lower) / (self.upper - self.lower), 0, 1)


def _options(method: str, options: Mapping[str, Any] | None) -> dict[str, Any]:
    merged = dict(DEFAULT_OPTIONS[method])
    for key, value in (options or {}).items():
        if key not in merged:
            raise ValueError(
                f"unknown option {key!r} for method {method!r}; known: {sorted(merged)}"
            )
        merged[key] = value
    return merged


class _Progress:
    """tqdm bar of evaluations with the best cost so far (no-op when disabled)."""

    def __init__(self, enabled: bool, total: int | None, desc: str):
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="eval", dynamic_ncols=True)

    def __call__(self, cost: float, best: float) -> None:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(best=f"{best:.4g}", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------------------------
# GA + pattern search (pymoo)
# --------------------------------------------------------------------------------------------


def _pymoo_parts():
    """pymoo classes (imported lazily: pymoo is only needed by the ga-ps method)."""
    from pymoo.algorithms.soo.nonconvex.pattern import (
        PatternSearch,
        calc_sign,
        exploration_move,
        pattern_move,
    )
    from pymoo.core.crossover import Crossover
    from pymoo.core.population import Population
    from pymoo.core.problem import Problem
    from pymoo.core.replacement import is_better
    from pymoo.core.selection import Selection
    from pymoo.core.survival import Survival
    from pymoo.core.termination import Termination
    from pymoo.operators.repair.bounds_repair import repair_random_init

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

        def _next(self):
            has_improved = is_better(self._explr, self._center)
            if not has_improved:
                self.n_not_improved += 1
                self._rho = self.init_rho**self.n_not_improved
                self._explr = yield from exploration_move(
                    self.problem,
                    self._center,
                    self._sign,
                    self._delta,
                    self._rho,
                    random_state=self.random_state,
                )
            else:
                self._direction = self._explr.X - self._center.X
                self._center = self._explr
                self._trial = yield pattern_move(
                    self.problem, self._center, self._direction, self.step_size
                )
                self._sign = calc_sign(self._direction)
                self._explr = yield from exploration_move(
                    self.problem,
                    self._trial,
                    self._sign,
                    self._delta,
                    self._rho,
                    random_state=self.random_state,
                )
            self.pop = Population.create(self._center, self._explr)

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
                    f"step {step:.3g} and mesh size {self.mesh:.3g} < step tolerance "
                    f"{self.step_tol:g}"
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

    return (
        UnitBatchProblem,
        StochasticUniformRankSelection,
        ScatteredCrossoverOrGaussianMutation,
        EliteSurvival,
        GATermination,
        PSTermination,
        SeededPatternSearch,
    )


def _run_pymoo(algorithm, problem, termination, seed: int):
    algorithm.setup(problem, termination=termination, seed=seed, verbose=False)
    while algorithm.has_next():
        algorithm.next()
    return algorithm


def _solve_ga_ps(
    problem: TuningProblem, scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts
) -> tuple[str, dict[str, Any]]:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.population import Population
    from pymoo.operators.mutation.nom import NoMutation
    from pymoo.operators.sampling.rnd import FloatRandomSampling

    (
        UnitBatchProblem,
        Selection,
        Variation,
        EliteSurvival,
        GATermination,
        PSTermination,
        PatternSearch,
    ) = _pymoo_parts()

    pop_size = int(opts["population_size"])
    if pop_size < 2:
        raise ValueError(f"population_size must be >= 2, got {pop_size}")
    n_elite = min(int(math.ceil(opts["elite_fraction"] * pop_size)), pop_size - 1)
    ga = GA(
        pop_size=pop_size,
        n_offsprings=pop_size - n_elite,
        sampling=FloatRandomSampling(),
        selection=Selection(),
        crossover=Variation(
            opts["crossover_fraction"],
            opts["mutation_scale"],
            opts["mutation_shrink"],
            opts["max_generations"],
        ),
        mutation=NoMutation(),
        survival=EliteSurvival(n_elite),
        eliminate_duplicates=True,
    )
    ga_termination = GATermination(
        opts["max_generations"],
        opts["max_stall_generations"],
        opts["function_tolerance"],
        opts["cost_limit"],
    )
    _run_pymoo(ga, UnitBatchProblem(scaling, evaluator, "ga"), ga_termination, seed)
    best = ga.opt[0]
    details: dict[str, Any] = {
        "ga_generations": ga_termination.generation,
        "ga_best_per_generation": list(ga_termination.best),
        "ga_reason": ga_termination.reason,
        "n_elite": n_elite,
        "ga_best_cost": float(best.F[0]),
        "ga_evaluations": evaluator.n_evaluations,
    }
    message = f"GA stopped after {ga_termination.generation} generations: {ga_termination.reason}"
    if not opts["pattern_search"]:
        return message, details

    contraction = float(opts["ps_contraction"])
    x0 = Population.new("X", np.atleast_2d(best.X), "F", np.atleast_2d(best.F))
    for ind in x0:
        ind.evaluated = {"F", "G", "H"}
    ps = PatternSearch(
        x0=x0,
        init_delta=float(opts["ps_initial_mesh"]) / contraction,
        init_rho=contraction,
    )
    ps_termination = PSTermination(
        opts["ps_max_iterations"],
        opts["ps_function_tolerance"],
        opts["ps_step_tolerance"],
        opts["ps_mesh_tolerance"],
        opts["ps_initial_mesh"],
        contraction,
    )
    n_before = evaluator.n_evaluations
    _run_pymoo(ps, UnitBatchProblem(scaling, evaluator, "ps"), ps_termination, seed)
    details.update(
        ps_iterations=ps_termination.iteration,
        ps_reason=ps_termination.reason,
        ps_final_mesh=ps_termination.mesh,
        ps_evaluations=evaluator.n_evaluations - n_before,
    )
    message += f"; PS stopped after {ps_termination.iteration} iterations: {ps_termination.reason}"
    return message, details


# --------------------------------------------------------------------------------------------
# CMA-ES (cma)
# --------------------------------------------------------------------------------------------


def _cma_seed(seed: int) -> int:
    """Non-zero seed for cma (cma treats 0 and None as 'seed from the clock')."""
    return int(np.random.SeedSequence(seed).generate_state(1)[0] % (2**31 - 1)) + 1


def _solve_cmaes(
    problem: TuningProblem, scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts
) -> tuple[str, dict[str, Any]]:
    import cma

    u0 = scaling.to_u(problem.initial_guess())
    cma_opts: dict[str, Any] = {
        "bounds": [0.0, 1.0],
        "seed": _cma_seed(seed),
        "maxfevals": int(opts["max_evaluations"]),
        "tolfun": float(opts["tolfun"]),
        "tolx": float(opts["tolx"]),
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
    }
    if opts["popsize"] is not None:
        cma_opts["popsize"] = int(opts["popsize"])
    if opts["cost_limit"] is not None:
        cma_opts["ftarget"] = float(opts["cost_limit"])
    es = cma.CMAEvolutionStrategy(u0, float(opts["sigma0"]), cma_opts)
    generations = 0
    while not es.stop():
        solutions = es.ask()
        costs = evaluator.evaluate(scaling.to_x(np.array(solutions)), stage="cmaes")
        es.tell(solutions, [float(c) for c in costs])
        generations += 1
    stop = {k: v for k, v in es.stop().items()}
    message = "CMA-ES stopped: " + ", ".join(f"{k}={v}" for k, v in stop.items())
    return message, {"generations": generations, "stop": stop, "popsize": es.popsize}


# --------------------------------------------------------------------------------------------
# BOBYQA (Drake NloptSolver)
# --------------------------------------------------------------------------------------------


def _solve_bobyqa(
    problem: TuningProblem, scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts
) -> tuple[str, dict[str, Any]]:
    from pydrake.solvers import NloptSolver, SolverOptions

    solver = NloptSolver()
    if not solver.available():
        raise RuntimeError("Drake's NloptSolver is not available in this build")
    solver_options = SolverOptions()
    sid = NloptSolver.id()
    solver_options.SetOption(sid, NloptSolver.AlgorithmName(), "LN_BOBYQA")
    solver_options.SetOption(sid, NloptSolver.MaxEvalName(), int(opts["max_evaluations"]))
    solver_options.SetOption(
        sid, NloptSolver.XRelativeToleranceName(), float(opts["x_relative_tolerance"])
    )
    x0 = np.clip(problem.initial_guess(), scaling.lower, scaling.upper)

    failures: list[BaseException] = []

    def cost(x: np.ndarray) -> float:
        try:
            return float(evaluator.evaluate(np.atleast_2d(x), stage="bobyqa")[0])
        except BaseException as error:  # NLopt would end the solve quietly: re-raised below
            failures.append(error)
            raise

    with problem.evaluating_with(cost):
        result = solver.Solve(problem.prog, x0, solver_options)
    if failures:
        raise failures[0]
    status = str(result.get_solution_result())
    message = f"NLopt LN_BOBYQA: {status}"
    return message, {"solution_result": status, "is_success": bool(result.is_success())}


_SOLVERS = {"ga-ps": _solve_ga_ps, "cmaes": _solve_cmaes, "bobyqa": _solve_bobyqa}


def _total_estimate(method: str, opts: dict[str, Any], n: int) -> int | None:
    if method == "ga-ps":
        total = int(opts["population_size"]) * (int(opts["max_generations"]) + 1)
        if opts["pattern_search"]:
            total += int(opts["ps_max_iterations"]) * (2 * n + 1)
        return total
    return int(opts["max_evaluations"])


def solve(
    problem: TuningProblem,
    method: str = "ga-ps",
    *,
    seed: int,
    executor: Executor | None = None,
    checkpoint_path: str | None = None,
    progress: bool = True,
    options: Mapping[str, Any] | None = None,
) -> TuningResult:
    """Minimise ``problem`` within the bounds of its program.

    Parameters
    ----------
    problem : TuningProblem
    method : {"ga-ps", "cmaes", "bobyqa"}
        See the module docstring.
    seed : int
        Seeds every random choice; with the same seed, problem and options, a run requests the
        same sequence of points (which is what lets a checkpointed rerun replay its log).
    executor : Executor, optional
        From :func:`~scooter_drake.executors.make_executor`; default in-process serial.
        The caller owns (and closes) it.
    checkpoint_path : str or Path, optional
        Append-only evaluation log; points already in it are not recomputed.
    progress : bool
        Show a tqdm bar of evaluations with the best cost so far.
    options : mapping, optional
        Overrides of :data:`DEFAULT_OPTIONS` ``[method]`` (unknown keys raise ``ValueError``).

    Returns
    -------
    TuningResult
    """
    if method not in _SOLVERS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    if not isinstance(problem, TuningProblem):
        raise TypeError(f"problem must be a TuningProblem, got {type(problem).__name__}")
    seed = int(seed)
    opts = _options(method, options)
    scaling = _Scaling(*problem.bounds())
    names = problem.parameters.names
    bar = _Progress(progress, _total_estimate(method, opts, problem.n), method)
    log = EvaluationLog(checkpoint_path) if checkpoint_path is not None else None
    evaluator = BatchEvaluator(
        objective=problem.objective,
        executor=executor,
        log=log,
        tag=f"{method} seed={seed}",
        penalty=float(opts["penalty"]),
        on_evaluation=bar,
    )
    t0 = time.perf_counter()
    try:
        message, details = _SOLVERS[method](problem, scaling, evaluator, seed, opts)
    finally:
        bar.close()
        if log is not None:
            log.close()
    wall = time.perf_counter() - t0
    if evaluator.best_x is None:
        raise RuntimeError(f"{method}: no finite evaluation")
    details["options"] = opts
    if log is not None:
        details["checkpoint_loaded"] = log.n_loaded
    return TuningResult(
        x=evaluator.best_x.copy(),
        cost=float(evaluator.best_cost),
        n_evaluations=evaluator.n_evaluations,
        history=evaluator.history_frame(names),
        wall_time_s=wall,
        method=method,
        seed=seed,
        message=message,
        names=list(names),
        n_objective_calls=evaluator.n_objective_calls,
        n_cached=evaluator.n_cached,
        details=details,
    )


# --------------------------------------------------------------------------------------------
# Restarts: the paper's convergence check
# --------------------------------------------------------------------------------------------


def restart_spread(
    runs: pd.DataFrame, problem: TuningProblem, threshold: float = 0.05
) -> pd.DataFrame:
    """Spread of the optimum over restarts.

    Parameters
    ----------
    runs : pandas.DataFrame
        From :func:`restarts` (one row per seed, a column per parameter and ``cost``).
    problem : TuningProblem
        For the names and the bound widths.
    threshold : float
        A parameter is flagged ``poorly_identified`` when its standard deviation over the
        restarts exceeds ``threshold`` times its bound width.

    Returns
    -------
    pandas.DataFrame
        Index: parameter names and ``cost``; columns ``mean, std, min, max, relative_spread``
        (``std / |mean|``, NaN at mean 0), ``width_fraction`` (``std / (upper - lower)``, NaN
        for the cost) and ``poorly_identified``.
    """
    lower, upper = problem.bounds()
    rows = []
    for j, name in enumerate([*problem.parameters.names, "cost"]):
        values = runs[name].to_numpy(dtype=float)
        mean = float(np.mean(values))
        std = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        width = float(upper[j] - lower[j]) if name != "cost" else math.nan
        width_fraction = std / width if name != "cost" else math.nan
        rows.append(
            {
                "name": name,
                "mean": mean,
                "std": std,
                "min": float(np.min(values)),
                "max": float(np.max(values)),
                "relative_spread": std / abs(mean) if mean != 0.0 else math.nan,
                "width_fraction": width_fraction,
                "poorly_identified": bool(name != "cost" and width_fraction > threshold),
            }
        )
    return pd.DataFrame(rows).set_index("name")


def restarts(
    problem: TuningProblem,
    method: str = "ga-ps",
    seeds: Iterable[int] = range(5),
    *,
    executor: Executor | None = None,
    checkpoint_path: str | None = None,
    progress: bool = True,
    options: Mapping[str, Any] | None = None,
    threshold: float = 0.05,
) -> pd.DataFrame:
    """Solve from several seeds (the paper's check of convergence to a global minimum).

    All runs share ``executor`` and ``checkpoint_path`` (records are tagged with the seed).

    Returns
    -------
    pandas.DataFrame
        One row per seed: ``seed, cost, n_evaluations, n_objective_calls, wall_time_s,
        message`` and one column per parameter. ``df.attrs["spread"]`` holds
        :func:`restart_spread` of it.
    """
    rows = []
    for seed in seeds:
        result = solve(
            problem,
            method,
            seed=int(seed),
            executor=executor,
            checkpoint_path=checkpoint_path,
            progress=progress,
            options=options,
        )
        rows.append(
            {
                "seed": int(seed),
                "cost": result.cost,
                "n_evaluations": result.n_evaluations,
                "n_objective_calls": result.n_objective_calls,
                "wall_time_s": result.wall_time_s,
                "message": result.message,
                **result.as_dict(),
            }
        )
    if not rows:
        raise ValueError("restarts needs at least one seed")
    runs = pd.DataFrame(rows)
    runs.attrs["spread"] = restart_spread(runs, problem, threshold)
    return runs
