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
  moves, each point asked for one at a time; with a parallel executor the two directions along
  a coordinate are computed as one batch, ``ps_speculative``, so that the second is ready when
  the first fails: the same points and decisions) from the GA best, initial mesh 0.2 in unit-scaled
  variables, contraction 0.5 after an unsuccessful exploration (pymoo never expands the mesh,
  MATLAB's GPS doubles it after a success); stop when the mesh is below 0.001, when the step
  and the mesh are both below 0.01, when the cost change and the mesh are below 0.001 and 0.01,
  or after 20 iterations (MATLAB ``patternsearch``'s MeshTolerance, StepTolerance,
  FunctionTolerance, MaxIterations).

``"cmaes"``: ``cma.CMAEvolutionStrategy`` in the unit box with bounds ``[0, 1]``, default
population, each population one batch for the executor.

``"bobyqa"``: Drake's ``NloptSolver`` with ``LN_BOBYQA`` on ``problem.prog`` (derivative-free;
the program's Python cost returns a zero gradient), one evaluation at a time. With the option
``x_resolution`` (a fraction of each variable's range; default None: off) the solve also stops
once its last 2 n + 1 points (the size of BOBYQA's interpolation set) all lie within that
fraction of the best point: its trust region has shrunk below the resolution the caller needs,
and on a rough objective BOBYQA would otherwise spend its budget in steps far below it
(:func:`_resolved`).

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
        # Both directions along a coordinate computed at once with a parallel executor: the same
        # search, the -delta step ready when +delta fails (False: one point at a time).
        "ps_speculative": True,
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
        "x_resolution": None,  # fraction of each range; None: off (see the module docstring)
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
        Points actually computed by the objective in this run (not from memory or the log),
        the pattern search's look-ahead included (``details["ps_speculative_evaluations"]`` of
        them were never asked for).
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
# GA + pattern search (pymoo, in scooter_drake.tuning.pymoo_algorithms)
# --------------------------------------------------------------------------------------------


def _solve_ga_ps(
    problem: TuningProblem, scaling: _Scaling, evaluator: BatchEvaluator, seed: int, opts
) -> tuple[str, dict[str, Any]]:
    # Imported here: pymoo is needed by the ga-ps method only.
    from scooter_drake.tuning.pymoo_algorithms import solve_ga_ps

    return solve_ga_ps(scaling, evaluator, seed, opts)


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


class _Resolved(Exception):
    """Raised from BOBYQA's cost callback to end the solve at the resolution (:func:`_resolved`)."""


def _resolved(evaluator: BatchEvaluator, scaling: _Scaling, resolution, n: int) -> bool:
    """True when the last ``2 n + 1`` points asked for all lie within ``resolution`` (a fraction
    of each variable's range, max-norm) of the best point so far."""
    window = 2 * n + 1
    if resolution is None or len(evaluator.history) < window or evaluator.best_x is None:
        return False
    best = scaling.to_u(evaluator.best_x)
    recent = np.array([scaling.to_u(row.x) for row in evaluator.history[-window:]])
    return bool(np.max(np.abs(recent - best)) <= float(resolution))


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
        if _resolved(evaluator, scaling, opts["x_resolution"], problem.n):
            raise _Resolved()  # NLopt ends the solve; the best point is the evaluator's
        try:
            return float(evaluator.evaluate(np.atleast_2d(x), stage="bobyqa")[0])
        except BaseException as error:  # NLopt would end the solve quietly: re-raised below
            failures.append(error)
            raise

    with problem.evaluating_with(cost):
        result = solver.Solve(problem.prog, x0, solver_options)
    if failures:
        raise failures[0]
    if _resolved(evaluator, scaling, opts["x_resolution"], problem.n):
        status = f"resolved: the last {2 * problem.n + 1} points within x_resolution"
        return f"LN_BOBYQA {status}", {"solution_result": status, "is_success": True}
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
