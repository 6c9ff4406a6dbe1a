"""``scooter-drake diagnose``: what is the model missing? Residuals, candidates, augmented model.

Steps (each in its own module):

1. residuals of the (tuned) model against every run over the whole maneuver window, with their
   structure (:mod:`scooter_drake.diagnosis.residuals`: bias, drift, dominant frequencies,
   energy per phase, whiteness against the sensor noise, correlation with states and inputs);
2. every candidate effect of the library fitted on the fitting runs and scored on held-out runs
   (:mod:`scooter_drake.diagnosis.attribution`), ranked by the information criterion;
3. the data-driven path for effects outside the library: a sparse regression of the
   longitudinal residual force and of the body residuals on state features
   (:mod:`scooter_drake.diagnosis.sindy`);
4. the augmented model (the best significant candidate added to the model, loadable by
   ``simulate``/``tune``/``validate``) and the error before and after: the paper's Eq. 4-9
   totals, Pearson R and RMS per signal and level, on fitting and held-out runs; residual
   figures before and after; one markdown report
   (:mod:`scooter_drake.diagnosis.report_writer`).
"""

import copy
import dataclasses
import time
from pathlib import Path

import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.attribution import (
    DEFAULT_SIGNALS,
    WINDOW,
    EffectModel,
    NoiseFloor,
    add_deviations,
    deletion_tests,
    effect_parameters,
    fit_candidate,
    parameter_text,
    rank_candidates,
    refine_onsets,
)
from scooter_drake.diagnosis.evidence import Evidence, with_values
from scooter_drake.diagnosis.report_writer import error_table as error_table  # re-exported
from scooter_drake.diagnosis.report_writer import write_report
from scooter_drake.diagnosis.verdict import MIN_SAMPLES, remembered_records
from scooter_drake.effects import default_candidates
from scooter_drake.evaluation.prepared import prepare_run
from scooter_drake.evaluation.validation import compare, simulate_levels
from scooter_drake.parameters import ParameterSet
from scooter_drake.runs import read_dataset
from scooter_drake.schema import BODY_SIGNALS, level_name

COST_SIGNALS = (
    "ax_deck_mps2",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)


@dataclasses.dataclass
class Diagnosis:
    table: pd.DataFrame  # ranked candidates (first forward step, on the base model)
    chosen: tuple  # the significant effects in the order found (empty: nothing missing)
    augmented: SimulationConfig
    before: dict  # validation tables of the base model
    after: dict  # ... of the augmented model
    residual_summary: pd.DataFrame | None
    sparse_terms: pd.DataFrame | None
    wall_time_s: float
    tables: list = dataclasses.field(default_factory=list)  # one ranked table per forward step
    joint: object = None  # CandidateResult of the joint refit (more than one effect chosen)
    onsets: str = ""
    laws: list = dataclasses.field(default_factory=list)  # sindy.ResidualLaw per signal
    deletion: pd.DataFrame | None = None  # final check: does each entered effect stay?
    entered: tuple = ()  # the effects the forward steps let in (chosen: those that stayed)
    verdict: str = "nothing_found"  # explained | partly_explained | nothing_found
    adequate: bool = False  # the final model's whole-record residual at its floor
    remaining_over_floor: float = float("nan")  # worst (signal, phase) RMS / floor, final
    before_over_floor: float = float("nan")  # ... of the base model
    worst: tuple = ("", "")  # (signal, phase) of the final model's worst cell
    record_before: pd.DataFrame | None = None  # whole-record residuals per signal and phase
    record_after: pd.DataFrame | None = None
    rejected: list = dataclasses.field(default_factory=list)  # refuted / implausible candidates
    notes: list = dataclasses.field(default_factory=list)  # checks passed narrowly (Evidence)
    model_choice: str = ""  # which model was diagnosed, and why
    law_loop: object = None  # LawLoopResult: the force law fitted in closed loop (or None)
    joint_fit: object = None  # ResidualScore of the chosen effects on the fitting runs
    law_loop_note: str = ""  # why no law was closed, when the model is not adequate
    sensor_check: pd.DataFrame | None = None  # the chosen effect refitted per sensor group


def _split(runs, fit_levels=None):
    """(fitting runs, held-out runs). ``fit_levels`` given: the runs of those levels are fitted
    on, the others held out. None (the default): the first repetition of every level is fitted
    on and the others held out (validation across runs: an effect is sized on every braking
    intensity, not only on the one where the model's tyre or brake law is most stretched, at
    the cost of one run a level), or, when a level has a single run, the heavy level."""
    if fit_levels is None:
        by_level: dict = {}
        for run in runs:
            by_level.setdefault(run.braking_level, []).append(run)
        if all(len(group) >= 2 for group in by_level.values()):
            fit = [group[0] for group in by_level.values()]
            return fit, [r for r in runs if r not in fit]
        fit_levels = {"heavy"}
    fit = [r for r in runs if level_name(r.braking_level) in fit_levels]
    held = [r for r in runs if level_name(r.braking_level) not in fit_levels]
    if not fit:
        raise ValueError(f"no run at the fitting level(s) {sorted(fit_levels)}")
    return fit, held


def _residual_analysis(config, runs, signals):
    """Residual structure per signal, pooled braking-phase laws, per-run sparse regressions."""
    from scooter_drake.diagnosis import laws as L
    from scooter_drake.diagnosis import residual_regression as RR
    from scooter_drake.diagnosis import residuals as R
    from scooter_drake.diagram import MakeScooterDiagram

    plant = MakeScooterDiagram(config).plant
    total_mass = plant.CalcTotalMass(plant.CreateDefaultContext())
    frames = simulate_levels(config, [r.braking_level for r in runs], after_s=2.0)
    t_b_sim = config.maneuver.t_brake_s
    laws = []
    for signal in signals:
        if signal == "ax_deck_mps2":
            target = "the longitudinal residual force m (a_x,meas - a_x,sim)"
            unit, scale = "N", total_mass
        elif signal.startswith("gyro_"):
            target, unit, scale = f"the {signal} residual", "rad/s", 1.0
        else:
            continue
        try:
            laws.append(
                L.best_subset_residual_law(
                    runs, frames, t_b_sim, signal, scale=scale, target=target, unit=unit
                )
            )
        except ValueError:
            continue
    rows, sparse = [], []
    for run in runs:
        sim = frames[run.braking_level]
        try:
            table = R.residual_report(run, sim, signals, t_b_sim)
        except ValueError:
            continue
        table.insert(0, "run_id", run.run_id)
        rows.append(table)
        try:
            terms = RR.describe_residuals(run, sim, t_b_sim, total_mass_kg=total_mass)
            terms.insert(0, "run_id", run.run_id)
            sparse.append(terms)
        except ValueError:
            pass
    summary = pd.concat(rows, ignore_index=True) if rows else None
    sparse_terms = pd.concat(sparse, ignore_index=True) if sparse else None
    return summary, sparse_terms, laws


def _onsets_measured(raw, onset: str) -> bool:
    if onset not in ("auto", "metadata", "detect"):
        raise ValueError(f"onset = {onset!r}: expected 'auto', 'metadata' or 'detect'")
    have = all(r.meta.t_brake_s is not None for r in raw)
    if onset == "metadata" and not have:
        missing = next(r.meta.run_id for r in raw if r.meta.t_brake_s is None)
        raise ValueError(f"run {missing}: onset = 'metadata' but its metadata has no t_brake_s")
    return onset == "metadata" or (onset == "auto" and have)


def choose_model(raw, model: SimulationConfig | None) -> tuple[SimulationConfig, str]:
    """The model to diagnose and why: the one given, else the rider the signals can test."""
    if model is not None:
        return model, "the model given (--model)"
    body = sorted({c for r in raw for c in r.data.columns if c.startswith("gyro_")})
    if body:
        from scooter_drake.tuning.workflow import load_model

        return load_model(None), (
            f"the anatomical rider with the default parameters: the data set has body signals "
            f"({', '.join(body[:3])}{', ...' if len(body) > 3 else ''})"
        )
    return SimulationConfig(), (
        "the lumped rider (one rigid body on the deck) with the default parameters: the data "
        "set has no body signal (gyro_*), so nothing in it can test a rider's joints"
    )


@dataclasses.dataclass
class _Campaign:
    """The runs a diagnosis fits and scores on, prepared once (see :func:`_prepare_campaign`)."""

    raw: list  # the runs as read
    runs: list  # prepared on the signals, unfiltered, onsets as read or detected
    fit: list  # the fitting runs (onsets refined on the base model when detected)
    held: list  # the held-out runs (same)
    signals: list  # the requested signals every run has
    noise: NoiseFloor
    measured_onsets: bool
    speed_factor: dict | None  # run_id -> measured / model cruise speed (match_speeds)
    # the paper's Eq. 4-9 signals of the error before and after: those diagnosed, else those
    # every run holds (a diagnosis on the wheel speeds alone still reports the paper's error)
    paper_signals: list = dataclasses.field(default_factory=list)
    unsimulated: list = dataclasses.field(default_factory=list)  # held, not simulated: left out
    # (cruise key, lead) -> SavedState of the diagnosed models, shared by the ranking, the joint
    # refit and the law loop (content-keyed: the base cruise is simulated once per lead)
    cruise_states: dict = dataclasses.field(default_factory=dict)


def _simulated(signals, model: SimulationConfig) -> list:
    """The ``signals`` the model simulates (the lumped rider has no body gyros)."""
    if model.model.rider == "lumped":
        return [s for s in signals if s not in BODY_SIGNALS]
    return list(signals)


def _paper_signals(raw, present, model: SimulationConfig) -> list:
    """The Eq. 4-9 signals the error before and after is given on (see :class:`_Campaign`):
    the diagnosed ones, else those every run holds and the model simulates."""
    diagnosed = [s for s in COST_SIGNALS if s in present]
    held = _simulated([s for s in COST_SIGNALS if all(s in r.data for r in raw)], model)
    if not (diagnosed or held):
        raise ValueError(
            f"none of the paper's Eq. 4-9 signals {list(COST_SIGNALS)} is both a column of "
            "every run and simulated by the model: the error before and after cannot be given"
        )
    return diagnosed or held


def _left_out(campaign: _Campaign, model: SimulationConfig) -> str:
    """The report's words on the signals the data hold and the model does not simulate."""
    if not campaign.unsimulated:
        return ""
    return (
        f"; the signals it does not simulate ({', '.join(campaign.unsimulated)}) are not "
        f"diagnosed (the {model.model.rider} rider has none)"
    )


def _prepare_campaign(raw, model, signals, fit_levels, onset, match_speeds) -> _Campaign:
    """Prepare the runs as read, split them, align detected onsets, match cruise speeds."""
    measured_onsets = _onsets_measured(raw, onset)
    columns = [s for s in signals if all(s in r.data for r in raw)]
    if not columns:
        raise ValueError(f"none of the signals {list(signals)} is a column of every run")
    present = _simulated(columns, model)  # a signal the model lacks cannot be compared
    if not present:
        raise ValueError(
            f"none of the signals {columns} that every run holds is simulated by the "
            f"{model.model.rider} rider model: nothing to diagnose"
        )
    paper_signals = _paper_signals(raw, present, model)
    runs = [
        prepare_run(r, present, body_cutoff_hz=None, onset_from_metadata=measured_onsets)
        for r in raw
    ]
    fit, held = _split(runs, None if fit_levels is None else set(fit_levels))
    noise = NoiseFloor.from_runs(runs, present)
    if not measured_onsets:  # detected onsets: align them once on the base model
        aligner = EffectModel(model, (), None, tuple(fit), noise, tuple(present))
        fit = list(refine_onsets(aligner, fit))
        held = list(refine_onsets(aligner, held)) if held else held
    speed_factor = None
    if match_speeds:
        matcher = EffectModel(model, (), None, tuple(fit), noise, tuple(present))
        matcher.match_speeds(runs)
        speed_factor = dict(matcher.speed_factor)
    return _Campaign(
        raw, runs, fit, held, present, noise, measured_onsets, speed_factor, paper_signals,
        [s for s in columns if s not in present],
    )  # fmt: skip


@dataclasses.dataclass
class _Selection:
    """What the forward selection and its final check found."""

    tables: list  # one ranked table per forward step
    chosen: list  # the effects chosen, in the order found (after the final check: those kept)
    augmented: SimulationConfig  # the model with them
    scores: tuple  # the base model's (fit, held-out) scores
    joint: object = None  # CandidateResult of the chosen effects' parameters (None: nothing)
    deletion: pd.DataFrame | None = None
    entered: tuple = ()  # the effects the forward steps let in


def _forward_selection(
    model,
    campaign: _Campaign,
    candidates,
    evidence: Evidence,
    *,
    max_effects,
    workers,
    max_evaluations,
    progress,
    executor=None,
    checkpoint=None,
) -> tuple[_Selection, dict]:
    """Add the best significant candidate, rank the rest on top of it, up to ``max_effects``.

    Of the candidates that enter a step, the best-ranked one that the whole record does not
    refute and whose fitted values are plausible is added (:class:`Evidence`).
    Returns the selection (before its final check) and the fitted result of each effect added.
    """
    remaining = list(candidates or default_candidates())
    tables, chosen = [], []
    augmented = copy.deepcopy(model)
    scores, results_of = None, {}
    while remaining and len(chosen) < max_effects:
        table, round_scores, results = rank_candidates(
            augmented,
            campaign.fit,
            campaign.held,
            candidates=remaining,
            signals=campaign.signals,
            noise=campaign.noise,
            workers=workers,
            max_evaluations=max_evaluations,
            progress=progress,
            refine=False,
            speed_factor=campaign.speed_factor,
            executor=executor,
            checkpoint=checkpoint,
            cruise_states=campaign.cruise_states,
        )
        scores = scores or round_scores  # the base model's scores (first round)
        tables.append(table)
        name = None
        for candidate in table[table.enters]["effect"]:
            accepted = evidence.check(candidate, results[candidate], augmented)
            remaining.remove(candidate)  # a rejected candidate is not offered again
            if accepted is not None:
                name, evidence.current = candidate, accepted
                break
        if name is None:
            break
        chosen.append(name)
        results_of[name] = _with_deviations(results[name], table, executor)
        augmented = with_values(augmented, results[name])
    return _Selection(tables, chosen, augmented, scores), results_of


def _with_deviations(result, table, executor):
    """``result`` given its parameters' deviations (the ranking fits without them,
    ``attribution._fit_one``), its row of ``table`` stating them."""
    if result.no_deviations and result.model is not None:
        add_deviations(result, executor=executor)
        table.loc[table["effect"] == result.name, "parameters"] = parameter_text(result)
    return result


def _final_check(
    model, selection: _Selection, results_of, campaign: _Campaign, max_evaluations, executor=None
):
    """Refit the chosen effects together, keep those the deletion test keeps, refit those (the
    runs of each evaluation on ``executor``).

    Updates ``selection`` in place (nothing to do when no effect was chosen).
    """
    chosen = selection.chosen
    if not chosen:
        return
    if len(chosen) > 1:
        joint = _joint_refit(
            model, chosen, selection.augmented, campaign, max_evaluations, executor
        )
    else:
        joint = results_of[chosen[0]]
    c = campaign
    deletion = deletion_tests(
        model, joint, c.fit, c.held, c.noise, c.signals, selection.scores, c.speed_factor,
        executor,
    )  # fmt: skip
    kept = [n for n in chosen if deletion.set_index("effect").loc[n, "significant"]]
    if kept and kept != chosen:  # refit what stays
        joint = _joint_refit(model, kept, selection.augmented, campaign, max_evaluations, executor)
    selection.joint, selection.deletion, selection.entered = joint, deletion, tuple(chosen)
    selection.chosen = kept
    selection.augmented = with_values(model, joint) if kept else copy.deepcopy(model)


def _before_after(model, selection: _Selection, campaign: _Campaign):
    """The paper's comparison of the base and the augmented model on the filtered runs.

    Returns (filtered runs, compared signals, base model's tables, augmented model's tables);
    without a chosen effect the augmented model's tables are the base model's.
    """
    cost_signals = campaign.paper_signals
    paper_runs = [  # filtered, as the paper compares
        prepare_run(r, cost_signals, onset_from_metadata=campaign.measured_onsets)
        for r in campaign.raw
    ]
    before = compare(model, paper_runs, signals=cost_signals)
    after = (
        compare(selection.augmented, paper_runs, signals=cost_signals)
        if selection.chosen
        else before
    )
    return paper_runs, cost_signals, before, after


def diagnose(
    dataset,
    out_dir,
    *,
    model: SimulationConfig | None = None,
    fit_levels=None,
    candidates=None,
    signals=DEFAULT_SIGNALS,
    workers: int = 2,
    max_evaluations: int = 40,
    max_effects: int = 2,
    onset: str = "auto",
    match_speeds: bool = True,
    overwrite: bool = False,
    progress: bool = True,
    scheduler: str | None = None,
) -> Diagnosis:
    """Run the whole diagnosis of ``model`` on ``dataset`` and write the report to ``out_dir``.

    Forward selection: every candidate is fitted and ranked; the best significant one is added
    to the model and the remaining candidates are ranked again on top of it, up to
    ``max_effects`` effects or until none is significant. With more than one effect chosen,
    their parameters are then refitted together. ``onset``: ``"metadata"`` aligns the runs at
    their metadata ``t_brake_s`` (a measured lever onset), ``"detect"`` detects the onset from
    the signals and refines it on the model, ``"auto"`` takes the metadata when every run has it.
    ``match_speeds`` (default on) makes the cruise speed a per-run nuisance: the model's motor
    cut-off is scaled so that it cruises at the run's measured speed, for the base model and
    again with every candidate on (its cruise-speed change is then no evidence, as the rider's
    or the motor's speed setting scatters from run to run; the effect shows in the acceleration
    and the braking). ``max_evaluations``: simulations per fitted parameter of each BOBYQA fit.

    The candidate fits run on ``workers`` local processes or on the Dask cluster at
    ``scheduler`` (``tcp://host:8786``). Each finished fit is checkpointed in
    ``<out_dir>/checkpoint/`` (:mod:`~scooter_drake.diagnosis.checkpoint`): a killed diagnosis
    run again with the same arguments resumes with the fits it had finished; the checkpoint is
    removed once the report is written.
    """
    from scooter_drake.diagnosis.checkpoint import FitCheckpoint
    from scooter_drake.executors import make_executor

    start = time.perf_counter()
    out_dir = Path(out_dir)
    if (out_dir / "report.md").exists() and not overwrite:
        raise FileExistsError(f"{out_dir / 'report.md'} exists: choose another folder")
    if max_effects < 1:
        raise ValueError(f"max_effects = {max_effects}: must be >= 1")
    raw = read_dataset(dataset)
    model, model_choice = choose_model(raw, model)
    campaign = _prepare_campaign(raw, model, signals, fit_levels, onset, match_speeds)
    c = campaign
    checkpoint = FitCheckpoint(out_dir / "checkpoint")
    # the base model's records made once (verdict.remembered_records)
    with remembered_records(), make_executor(workers=workers, scheduler=scheduler) as executor:
        evidence = Evidence.of(model, c.runs, c.signals, c.noise, c.speed_factor, executor)
        analysis = _residual_analysis(model, c.runs, c.signals)
        evidence.force_law = next((law for law in analysis[2] if law.unit == "N"), None)
        selection, results_of = _forward_selection(
            model, campaign, candidates, evidence, max_effects=max_effects, workers=workers,
            max_evaluations=max_evaluations, progress=progress, executor=executor,
            checkpoint=checkpoint,
        )  # fmt: skip
        _final_check(model, selection, results_of, campaign, max_evaluations, executor)
        paper_runs, cost_signals, before, after = _before_after(model, selection, campaign)
        diagnosis = _diagnosis_of(selection, campaign, evidence, before, after, analysis)
        diagnosis.sensor_check, disagree = _sensor_check(
            model, selection, campaign, executor, max_evaluations
        )
        diagnosis.notes += disagree
        if not diagnosis.adequate:
            diagnosis.law_loop, diagnosis.law_loop_note = _close_force_law(
                model, diagnosis, campaign, max_evaluations, executor
            )
    diagnosis.model_choice = model_choice + _left_out(campaign, model)
    diagnosis.wall_time_s = time.perf_counter() - start
    base_fit, base_held = selection.scores[WINDOW]  # the braking window's
    fit, held = campaign.fit, campaign.held
    write_report(diagnosis, out_dir, fit, held, base_fit, base_held, paper_runs, cost_signals)
    checkpoint.remove()
    return diagnosis


def _diagnosis_of(selection: _Selection, campaign: _Campaign, evidence, before, after, analysis):
    """The :class:`Diagnosis` of a finished selection: the verdict on the whole record, the
    residual ``analysis`` of the base model (:func:`_residual_analysis`), the error before and
    after."""
    chosen, augmented = selection.chosen, selection.augmented
    verdict, adequate, remaining, worst_signal, worst_phase, after_table = evidence.verdict(
        chosen, augmented
    )
    residual_summary, sparse_terms, laws = analysis
    judged = evidence.before[evidence.before.n >= MIN_SAMPLES]
    return Diagnosis(
        table=selection.tables[0],
        chosen=tuple(chosen),
        augmented=augmented,
        before=before,
        after=after,
        residual_summary=residual_summary,
        sparse_terms=sparse_terms,
        wall_time_s=0.0,
        tables=selection.tables,
        joint=selection.joint if len(chosen) > 1 else None,
        deletion=selection.deletion,
        entered=selection.entered,
        onsets=(
            "measured (metadata t_brake_s)" if campaign.measured_onsets else "detected and refined"
        ),
        laws=laws,
        verdict=verdict,
        adequate=adequate,
        remaining_over_floor=remaining,
        before_over_floor=float(judged.ratio.max()) if len(judged) else float("nan"),
        worst=(worst_signal, worst_phase),
        record_before=evidence.before,
        record_after=after_table,
        rejected=evidence.rejected,
        notes=list(evidence.notes) + _identification_notes(selection, chosen),
        joint_fit=selection.joint.fit if chosen and selection.joint is not None else None,
    )


def _sensor_check(model, selection, campaign: _Campaign, executor, max_evaluations):
    """(table, notes) of the one chosen effect refitted on each sensor group (consistency:
    nothing to check unless one effect fitted on the braking window was chosen)."""
    from scooter_drake.diagnosis import consistency

    c = campaign
    return consistency.check(
        model, selection.joint, c.fit, c.noise, c.signals, c.speed_factor, executor,
        max_evaluations,
    )  # fmt: skip


def _identification_notes(selection, chosen) -> list:
    """Notes on the chosen effects' parameters that the data do not fix one by one."""
    if not chosen or selection.joint is None:
        return []
    return selection.joint.identification_notes()


def _close_force_law(model, diagnosis: Diagnosis, campaign: _Campaign, max_evaluations, executor):
    """(LawLoopResult, "") for the base model's significant force law turned into the generic
    effect ``residual_force`` on the base model and fitted in closed loop, with its height;
    (None, why) else. The law is of the base model's residual: it may stand for an effect the
    selection took a library effect for (the report compares the two)."""
    from scooter_drake.diagnosis.law_loop import close_law_loop, law_refusal

    force = [law for law in diagnosis.laws if law.unit == "N"]
    if not force:
        return None, "no force law (the data set has no deck accelerometer)"
    refusal = law_refusal(force[0])
    if refusal is not None:
        return None, refusal
    c = campaign
    result = close_law_loop(
        force[0], model, c.fit, c.held, c.noise, c.signals,
        speed_factor=c.speed_factor, max_evaluations=max_evaluations, fit_height=True,
        executor=executor, cruise_states=c.cruise_states,
    )  # fmt: skip
    return result, "" if result is not None else "the law could not be closed"


def _joint_refit(model, chosen, augmented, campaign: _Campaign, max_evaluations, executor=None):
    """Refit the chosen effects' parameters together, from the values of the forward steps."""
    start = {f"{name}.{k}": v for name in chosen for k, v in augmented.effects[name].items()}
    parameters = ParameterSet(
        [dataclasses.replace(p, initial=float(start[p.name])) for p in effect_parameters(chosen)]
    )
    c = campaign
    joint = EffectModel(model, tuple(chosen), parameters, tuple(c.fit), c.noise, tuple(c.signals))
    joint.speed_factor = dict(c.speed_factor or {})
    joint.evaluator.cruise_states = c.cruise_states
    return fit_candidate(joint, tuple(c.held), max_evaluations=max_evaluations, executor=executor)
