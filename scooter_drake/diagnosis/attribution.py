"""Which physical effect is the model missing? Fit each candidate, score it, rank them.

For every candidate effect of the library (:mod:`scooter_drake.effects`) the effect is
added to the (tuned) model, its one to three parameters are fitted with the rider gains held at
their tuned values, and the candidate is scored on the fitting runs and on held-out runs.

The error measure (:mod:`~scooter_drake.diagnosis.likelihood`): each residual (measured -
simulated, aligned at the run's braking onset) divided by the run's sensor noise, and a model
discrepancy of its own variance in every (run, signal, phase) cell, profiled out; -2 ln L = J.
Where a candidate is simulated (the braking window, or the record before the onset for an
effect that acts before it) is :mod:`~scooter_drake.diagnosis.effect_model`'s.

Score: the drop in RSS_w (reported), and the Bayesian information criterion
``BIC = (N_eff / N) J + k ln(N_eff)`` with k the number of fitted parameters and
``N_eff = N (1 - rho) / (1 + rho)`` the effective number of samples for residuals with lag-1
autocorrelation rho (Bartlett; the residual of a model error is far from white, and counting
every 5 ms sample as independent would make any tiny improvement "significant"). A candidate is
significant when its BIC is lower than the base model's (scored the same way) by more than
``BIC_THRESHOLD`` (10: "very strong" evidence, Kass & Raftery, J Am Stat Assoc 90 (1995)
773-795) *and*, with its parameters frozen at the values fitted on the fitting runs, it lowers
the held-out error by a log-likelihood ratio ``N_eff,held (J_held - J_held,base) / N_held <
-HELD_OUT_THRESHOLD`` (2: "positive" evidence on data the fit never saw, nothing fitted there so
no penalty). An effect that only soaks up the fitting runs' noise passes the first test by
chance at most and the second not at all.

Onsets. The runs are aligned at their braking onset. When every run's metadata gives the lever
onset (``t_brake_s``, e.g. from a brake-lever switch) it is used as measured; otherwise the onset
is detected from the signals and then refined by a shift of at most +/-15 ms that best aligns
the base model (:func:`refine_onsets`). A brake dead time is then indistinguishable from the
onset and is absorbed in the alignment: it is observable only with a measured lever onset.

Cost of an evaluation: see :mod:`~scooter_drake.diagnosis.effect_model`.
"""

import contextlib
import dataclasses
import functools
import math
import time
from collections.abc import Sequence

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis import identifiability, screening
from scooter_drake.diagnosis.candidate_table import (  # noqa: F401 (re-exported)
    BIC_THRESHOLD,
    ENTRY_DROP_PERCENT,
    HELD_OUT_THRESHOLD,
    WINDOW,
    candidate_table,
    fit_mode,
    held_out_delta,
    parameter_text,
    table_row,
)
from scooter_drake.diagnosis.effect_model import (  # noqa: F401 (re-exported)
    DEFAULT_SIGNALS,
    EffectModel,
    FitScore,
    NoiseFloor,
)
from scooter_drake.diagnosis.likelihood import ResidualScore, score
from scooter_drake.effects import default_candidates, registry
from scooter_drake.parameters import Parameter, ParameterSet


def effect_parameters(names: Sequence[str]) -> ParameterSet:
    """The bounded parameters of the named effects, as tuning parameters."""
    known = registry()
    params = []
    for name in names:
        for p in known[name].parameters:
            start = p.neutral if p.lower <= p.neutral <= p.upper else 0.5 * (p.lower + p.upper)
            params.append(
                Parameter(
                    name=f"{name}.{p.name}",
                    path=f"effects.{name}.{p.name}",
                    lower=p.lower,
                    upper=p.upper,
                    initial=start,
                    unit=p.unit,
                    description=p.description,
                )
            )
    return ParameterSet(params)


@dataclasses.dataclass
class CandidateResult:
    name: str
    x: np.ndarray
    names: list
    units: list
    fit: ResidualScore
    held_out: ResidualScore | None
    evaluations: int
    wall_time_s: float
    uncertainty: np.ndarray  # marginal 1-sigma (identifiability.covariance; nan if unknown)
    record: bool = False  # fitted and scored on the whole record (else the braking window)
    through_braking: bool = False  # ... the record through the braking (EffectModel)
    covariance: np.ndarray | None = None  # of the parameters (None: the Hessian not definite)
    # not fitted: the screen predicted too small a drop (diagnosis.screening); x is the start
    screened: bool = False
    predicted_drop: float = math.nan  # the screen's predicted drop of -2 ln L (nan: no screen)
    no_deviations: bool = False  # the Hessian not computed (fit_candidate's ``uncertainty``)
    records: dict | None = None  # run id -> record at x (fit_candidate's ``records``)
    # the model fitted (set by rank_candidates, for add_deviations; not checkpointed)
    model: object = dataclasses.field(default=None, repr=False, compare=False)

    def identification_notes(self) -> list:
        """Pairs of parameters the data do not fix separately (identifiability module)."""
        return identifiability.identification_notes(
            self.name, self.names, self.units, self.x, self.covariance
        )


#: BOBYQA's resolution in a candidate fit, a fraction of each parameter's search range (0.15 ms
#: of a brake dead time, 0.0015 m^2 of a drag area, 2e-4 rad of grade): it stops once its last
#: 2 k + 1 points lie that close to its best. On the record's rough objective BOBYQA otherwise
#: crept on in steps of 1e-5 of the range until its budget (a drag area fit on the scatter-on
#: rig: all 40 evaluations, the last 26 within 0.0013 m^2 of the end point; session 14).
FIT_RESOLUTION = 1e-3


class _KeepsBest:
    """``model``'s fit objective, keeping the frames of the best point it was asked for: the
    fit's score there is then not simulated again (a simulation is deterministic). It remembers
    every cost it computed (a search that asks for a point again, as a fit after its screen
    does, is not simulated again) and the frames of the first point (the start)."""

    def __init__(self, model: EffectModel, executor=None):
        self.model, self.executor = model, executor  # the runs on ``executor`` when given
        self.cost, self.x, self.frames = math.inf, None, None
        self.known: dict = {}  # x.tobytes() -> cost
        self.first = None  # (x, frames) of the first point asked for

    def __call__(self, x) -> float:
        x = np.array(x, dtype=float)
        key = x.tobytes()
        if key in self.known:
            return self.known[key]
        cost, frames = self.model.objective_and_frames(x, self.executor)
        self.known[key] = cost
        if self.first is None:
            self.first = (x, frames)
        if cost < self.cost:  # the BatchEvaluator's rule for its best point
            self.cost, self.x, self.frames = cost, x, frames
        return cost

    @property
    def simulations(self) -> int:
        return len(self.known)

    def score(self, x) -> ResidualScore:
        if self.frames is not None and np.array_equal(self.x, x):
            return self.model.score_frames(self.frames, self.model.runs)
        return self.model.score_at(x, None, self.executor)


def fit_candidate(
    model: EffectModel,
    held_out_runs=(),
    *,
    max_evaluations: int = 40,
    objective=None,
    executor=None,
    uncertainty: bool = True,
    records=False,
):
    """Fit ``model``'s effect parameters (BOBYQA, to :data:`FIT_RESOLUTION`) and score it on
    fitting and held-out runs (``objective``: a :class:`_KeepsBest` of ``model`` that already
    holds some points, from :func:`screen_or_fit`). Each evaluation's runs on ``executor`` when
    given (a fit in the main process; a fit on a worker simulates there). ``uncertainty``: the
    parameters' deviations from the finite-difference Hessian, k (k + 3) / 2 simulations more
    for k parameters (False: nan, no covariance; :func:`add_deviations` adds them later).
    ``records`` (True, False or a test of the fitted result, e.g. :func:`enters` against the
    base model's scores): a fit on the whole records through the braking returns its records
    at x too (fitting and held-out runs: the evidence check of a candidate that enters asks
    for them next, :func:`_fit_all`).

    ``max_evaluations`` is the budget per fitted parameter: a brake lag's dead time and time
    constant trade against each other along a narrow valley, and with 40 evaluations for both
    BOBYQA stopped at 38.9 + 81.8 ms on a 40 + 80 ms truth (2.8 x the floor left in the rear
    wheel's braking); with 80 it converged in 86, at 39.8 + 80.2 ms (session 9).
    """
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    start = time.perf_counter()
    objective = objective or _KeepsBest(model, executor)
    result = solve(
        TuningProblem(model.parameters, objective),
        method="bobyqa",
        seed=0,
        progress=False,
        options={
            "max_evaluations": max_evaluations * max(1, len(model.parameters)),
            "x_resolution": FIT_RESOLUTION,
        },
    )
    x = np.asarray(result.x, dtype=float)
    fit = objective.score(x)
    held = model.simulate(x, held_out_runs, executor) if held_out_runs else {}
    out = CandidateResult(
        name="+".join(model.effect_names),
        x=x,
        names=model.parameters.names,
        units=[p.unit for p in model.parameters],
        fit=fit,
        held_out=model.score_frames(held, held_out_runs) if held_out_runs else None,
        evaluations=result.n_evaluations,
        wall_time_s=math.nan,
        uncertainty=np.full(len(x), np.nan),
        record=bool(model.record),
        through_braking=bool(model.through_braking),
    )
    out.no_deviations = not uncertainty
    if uncertainty:
        add_deviations(out, model, executor)
    through = model.record and model.through_braking and np.array_equal(objective.x, x)
    if through and (records is True or (callable(records) and records(out))):
        out.records = {**objective.frames, **held}
    out.wall_time_s = time.perf_counter() - start
    return out


def add_deviations(result: CandidateResult, model: EffectModel | None = None, executor=None):
    """``result`` given its parameters' deviations and covariance (the Hessian of the fit
    objective of ``model``, default ``result.model``, at its x: k (k + 3) / 2 simulations, each
    point's runs on ``executor``; the numbers of the fit's own Hessian, as a simulation is
    deterministic). Returns ``result``."""
    model = result.model if model is None else model

    def objective(x) -> float:
        return model.objective_and_frames(np.asarray(x, dtype=float), executor)[0]

    h = identifiability.hessian(objective, model.parameters, result.x, result.fit.objective)
    result.uncertainty, result.covariance = identifiability.covariance(h, result.fit.n_eff)
    result.no_deviations = False
    return result


def screen_or_fit(
    model: EffectModel,
    held_out_runs=(),
    *,
    max_evaluations: int = 40,
    uncertainty: bool = True,
    records=False,
):
    """A single-parameter candidate screened on BOBYQA's first three points (:mod:`~scooter_drake.
    diagnosis.screening`): not fitted (``screened``, at its start, with no held-out score: the
    caller gives it the base model's, which the candidate at its neutral value is) when the
    drop the screen predicts is too small; else fitted by :func:`fit_candidate`, which takes
    those three points from the screen (the same result, no simulation more). ``uncertainty``
    and ``records`` as in :func:`fit_candidate`."""
    from scooter_drake.tuning.problem import TuningProblem
    from scooter_drake.tuning.solvers import solve

    budget = {"max_evaluations": max_evaluations, "uncertainty": uncertainty, "records": records}
    fitted = functools.partial(fit_candidate, model, held_out_runs, **budget)
    if len(model.parameters or ()) != 1:
        return fitted()
    start = time.perf_counter()
    objective = _KeepsBest(model)
    first = solve(TuningProblem(model.parameters, objective), method="bobyqa", seed=0,
                  progress=False, options={"max_evaluations": screening.POINTS})  # fmt: skip
    p = model.parameters[0]
    x0, frames = objective.first
    if frames is None:  # the start diverged: fit it (the search says what it can)
        return fitted(objective=objective)
    fit = model.score_frames(frames, model.runs)
    costs = first.history["cost"].to_numpy()
    drop = screening.predicted_drop(first.history[p.name].to_numpy(), costs, p.lower,
                                    p.upper, fit.objective, fit.n)  # fmt: skip
    if np.any(costs >= FitScore.diverged) or screening.worth_fitting(drop, fit.n):
        result = fitted(objective=objective)
        result.predicted_drop = drop
        result.wall_time_s = time.perf_counter() - start  # the screen's simulations included
        return result
    return CandidateResult(
        name="+".join(model.effect_names), x=x0, names=model.parameters.names, units=[p.unit],
        fit=fit, held_out=None, evaluations=objective.simulations,
        wall_time_s=time.perf_counter() - start, uncertainty=np.full(1, np.nan),
        record=bool(model.record), through_braking=bool(model.through_braking),
        screened=True, predicted_drop=drop,
    )  # fmt: skip


def _fit_one(args):
    """One candidate's fit (on a worker). With the base scores of its fit mode (``base``: a
    ranking) without its parameters' deviations, which the forward selection adds to the
    candidate it takes (:func:`add_deviations`): the Hessian costs k (k + 3) / 2 simulations,
    73 s of road friction's record fit on the default rig data and 65 s of the grade's
    (session 16), and neither was taken; and with its records when it enters
    (``fit_candidate``'s ``records``)."""
    model, held_out, max_evaluations, base = args
    if base is None:
        return screen_or_fit(model, held_out, max_evaluations=max_evaluations)
    when = functools.partial(enters, base=base)
    return screen_or_fit(model, held_out, max_evaluations=max_evaluations, uncertainty=False,
                         records=when)  # fmt: skip


def enters(result: CandidateResult, base: tuple) -> bool:
    """Whether the fitted ``result`` enters the selection (:func:`candidate_table`'s
    ``enters``) against the base model's (fitting, held-out) scores ``base`` of its mode."""
    return table_row(result, *base)["enters"]


def refine_onsets(model: "EffectModel", runs, *, span_s: float = 0.015, step_s: float = 0.0005):
    """Runs with their braking onset moved by the shift (within +/- ``span_s``) that best aligns
    them with ``model``: the onset detector's +/-5 ms scatter would otherwise dominate the
    residual of the sharp deck a_x transient and of a locking wheel at the onset.
    """
    frames = model.simulate(np.zeros(0), runs)
    t_b_sim = model.base.maneuver.t_brake_s
    refined = []
    for run in runs:
        best, best_shift = math.inf, 0.0
        for shift in np.arange(-span_s, span_s + 1e-12, step_s):
            trial = dataclasses.replace(run, t_brake_s=run.t_brake_s + shift)
            s = score({run.run_id: frames[run.run_id]}, [trial], model.noise,
                      t_b_sim, model.signals, model.pre_s, model.post_s)  # fmt: skip
            if s.rss_w < best:
                best, best_shift = s.rss_w, shift
        refined.append(dataclasses.replace(run, t_brake_s=run.t_brake_s + best_shift))
    return tuple(refined)


def rank_candidates(
    base: SimulationConfig,
    fit_runs,
    held_out_runs=(),
    *,
    candidates: Sequence[str] | None = None,
    signals: Sequence[str] = DEFAULT_SIGNALS,
    noise: NoiseFloor | None = None,
    workers: int = 1,
    max_evaluations: int = 40,
    progress: bool = True,
    match_speeds: bool = False,
    refine: bool = True,
    speed_factor: dict | None = None,
    scheduler: str | None = None,
    checkpoint=None,
    executor=None,
    cruise_states: dict | None = None,
):
    """Fit every candidate; returns (ranked table, base scores, candidate results).

    The fits run on ``executor`` when given (an open :func:`~scooter_drake.executors.
    make_executor`), else on ``workers`` local processes or the Dask cluster at ``scheduler``; with
    a ``checkpoint`` (:class:`~scooter_drake.diagnosis.checkpoint.FitCheckpoint`) each finished
    fit is stored at once and a fit already stored is not made again.

    ``match_speeds`` scales the model's motor cut-off per run so that its cruise speed is the
    run's (for campaigns whose cruise speed scatters). It also hides a cruise-speed change that
    an effect causes (drag lowers the cruise speed), so it is off by default. ``refine`` aligns
    detected onsets on the base model (:func:`refine_onsets`); off when the onsets are measured.
    ``cruise_states``: a dict of cruise states to use and fill (shared with later fits of the
    same data: :class:`~scooter_drake.evaluation.evaluator.ModelEvaluator` keys them by content).
    """
    fit_runs, held_out_runs = tuple(fit_runs), tuple(held_out_runs)
    all_runs = fit_runs + held_out_runs
    signals = tuple(s for s in signals if all(s in r.data for r in all_runs))
    noise = noise or NoiseFloor.from_runs(all_runs, signals)
    candidates = list(candidates or default_candidates())
    base_model = EffectModel(base, (), None, fit_runs, noise, signals)
    if cruise_states is not None:
        base_model.evaluator.cruise_states = cruise_states
    if speed_factor is not None:  # measured once by the caller (EffectModel.match_speeds)
        base_model.speed_factor = dict(speed_factor)
    elif match_speeds:
        base_model.match_speeds(all_runs)
    if refine:  # detected onsets: align them on the base model (see the module docstring)
        fit_runs = refine_onsets(base_model, fit_runs)
        if held_out_runs:
            held_out_runs = refine_onsets(base_model, held_out_runs)
    base_model.runs = fit_runs
    models = []
    for name in candidates:
        model = EffectModel(base, (name,), effect_parameters([name]), fit_runs, noise, signals)
        model.speed_factor = dict(base_model.speed_factor)
        models.append(model.share_cruise_states(base_model))
    from scooter_drake.executors import make_executor

    with contextlib.ExitStack() as stack:
        if executor is None:
            executor = stack.enter_context(make_executor(workers=workers, scheduler=scheduler))
        base_model.prepare(all_runs, executor)  # the shared cruise states, on the workers
        base_scores = _base_scores(base_model, models, held_out_runs, executor)
        jobs = [(m, held_out_runs, max_evaluations, base_scores[fit_mode(m)]) for m in models]
        results = _fit_all(jobs, all_runs, executor, checkpoint, progress)
    by_name = {"+".join(m.effect_names): m for m in models}
    for r in results:  # a screened candidate is at its neutral value: the base model
        r.model = by_name[r.name]
        if r.screened and held_out_runs:
            r.held_out = base_scores[fit_mode(r)][1]
    table = candidate_table(results, base_scores)
    return table, base_scores, {r.name: r for r in results}


def _base_scores(base_model: EffectModel, models, held_out_runs, executor) -> dict:
    """(record, through braking) -> (fit, held-out) scores of the base model in each fit mode
    of ``models``, each model given the cells of its mode (the record's runs on ``executor``)."""
    base_scores = {}
    for mode in sorted({WINDOW} | {fit_mode(m) for m in models}):
        plain = base_model if mode == WINDOW else base_model.plain_as(*mode)
        base_scores[mode] = plain_scores(plain, held_out_runs, executor)
        for m in models:
            if fit_mode(m) == mode:
                m.share_cells(plain)
    return base_scores


def plain_scores(plain: EffectModel, held_out_runs, executor=None) -> tuple:
    """(fitting, held-out or None) scores of a model without candidate (labels its cells); a
    whole record's runs on ``executor`` when given."""
    held = plain.score_at(np.zeros(0), held_out_runs, executor) if held_out_runs else None
    return plain.score_at(np.zeros(0), None, executor), held


def _fit_all(jobs, all_runs, executor, checkpoint, progress) -> list:
    """Results of the fit ``jobs`` (model, held-out runs, budget, base scores of its mode:
    :func:`_fit_one`), records returned remembered (:func:`_remember`): from the checkpoint when
    stored there, else fitted in parallel on ``executor`` and stored as each one finishes."""
    from tqdm import tqdm

    from scooter_drake.diagnosis.checkpoint import fit_key

    keys = [fit_key(m, held, budget) for m, held, budget, *_ in jobs]
    stored = {k: checkpoint.get(k) for k in keys} if checkpoint is not None else {}
    results = [r for r in stored.values() if r is not None]
    todo = [(job, k) for job, k in zip(jobs, keys, strict=True) if stored.get(k) is None]
    todo.sort(key=lambda item: fit_cost_class(item[0][0]), reverse=True)  # longest first
    for (model, *_), _ in todo:
        model.prepare(all_runs)  # cruise states computed here, not once per worker
    if progress:
        print(f"{len(results)} candidate fit(s) from the checkpoint, {len(todo)} to fit",
              flush=True)  # fmt: skip
    if not todo:
        return results
    bar = tqdm(total=len(todo), desc="candidates", unit="effect", disable=not progress)
    for index, result in executor.map_as_completed(_fit_one, [job for job, _ in todo]):
        _remember(todo[index][0], result)
        if checkpoint is not None:
            checkpoint.put(todo[index][1], result)
        results.append(result)
        bar.update()
    bar.close()
    return results


def _remember(job, result: CandidateResult) -> None:
    """The records a fit returned (``result.records``: a whole-record candidate that enters)
    kept for its evidence check (``verdict.remember_records``; 45 s of road friction's records
    on the default rig data, session 17), and taken off the result (not checkpointed)."""
    from scooter_drake.diagnosis.verdict import remember_records

    model, held_out = job[0], job[1]
    if result.records:  # whole records through the braking (fit_candidate)
        runs = tuple(model.runs) + tuple(held_out)
        remember_records(model.config_at(result.x), runs, model.speed_factor or None,
                         result.records)  # fmt: skip
    result.records = None


def fit_cost_class(model: EffectModel) -> tuple:
    """A fit's expected cost, for ordering: (whole record through the braking, whole record,
    parameters). The fits go to the workers longest first (the longest-processing-time rule:
    on the default rig data the record fits took 25-67 s an evaluation against the window
    fits' 3-4 s, and the slowest, started last, ran alone for 18 min; session 14)."""
    return (bool(model.record and model.through_braking), bool(model.record),
            len(model.parameters or ()))  # fmt: skip


def deletion_tests(
    base: SimulationConfig, joint: CandidateResult, fit_runs, held_out_runs, noise, signals,
    base_scores, speed_factor: dict | None = None, executor=None,
) -> pd.DataFrame:  # fmt: skip
    """Does each effect of a fitted multi-effect model earn its place? One row per effect.

    The final model (every chosen effect at its jointly fitted values) is compared with the
    same model without that effect (its parameters at their neutral values, the others
    frozen): ``delta BIC`` with the final model's effective sample count, and the held-out
    log-likelihood ratio. An effect stays when both pass the thresholds of
    :func:`candidate_table` (``significant``). The runs of each score on ``executor`` when given.
    """
    names = joint.name.split("+")
    fit_runs, held_out_runs = tuple(fit_runs), tuple(held_out_runs)
    n_eff = joint.fit.n_eff
    k_all = len(joint.x)
    rows = []
    for name in names:
        others = [n for n in names if n != name]
        if others:
            keep = [i for i, p in enumerate(joint.names) if not p.startswith(name + ".")]
            model = EffectModel(base, tuple(others), effect_parameters(others), fit_runs,
                                noise, tuple(signals), record=joint.record,
                                through_braking=joint.through_braking)  # fmt: skip
            model.speed_factor = dict(speed_factor or {})
            x = joint.x[keep]
            without_fit = model.score_at(x, None, executor)
            without_held = model.score_at(x, held_out_runs, executor) if held_out_runs else None
            k = len(keep)
        else:
            if fit_mode(joint) not in base_scores:
                plain = EffectModel(base, (), None, fit_runs, noise, tuple(signals),
                                    record=joint.record,
                                    through_braking=joint.through_braking)  # fmt: skip
                plain.speed_factor = dict(speed_factor or {})
                base_scores[fit_mode(joint)] = plain_scores(plain, held_out_runs, executor)
            without_fit, without_held = base_scores[fit_mode(joint)]
            k = 0
        row = {
            "effect": name,
            "delta BIC": joint.fit.bic(k_all, n_eff) - without_fit.bic(k, n_eff),
            "fit error drop [%]": 100 * (1 - joint.fit.rss_w / without_fit.rss_w),
        }
        held_ok = True
        if without_held is not None and joint.held_out is not None:
            row["held-out delta"] = held_out_delta(joint.held_out, without_held)
            held_ok = row["held-out delta"] < -HELD_OUT_THRESHOLD
        row["significant"] = bool(row["delta BIC"] < -BIC_THRESHOLD and held_ok)
        rows.append(row)
    return pd.DataFrame(rows)
