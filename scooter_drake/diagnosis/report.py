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
   figures before and after; one markdown report.
"""

import copy
import dataclasses
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from scooter_drake.config import SimulationConfig, dump_config  # noqa: E402
from scooter_drake.diagnosis.attribution import (  # noqa: E402
    DEFAULT_SIGNALS,
    EffectModel,
    NoiseFloor,
    deletion_tests,
    effect_parameters,
    fit_candidate,
    rank_candidates,
    refine_onsets,
)
from scooter_drake.effects import default_candidates  # noqa: E402
from scooter_drake.evaluation.prepared import prepare_run  # noqa: E402
from scooter_drake.evaluation.validation import compare, simulate_levels  # noqa: E402
from scooter_drake.io import atomic_write, write_frame  # noqa: E402
from scooter_drake.parameters import ParameterSet  # noqa: E402
from scooter_drake.runs import read_dataset  # noqa: E402
from scooter_drake.schema import level_name  # noqa: E402
from scooter_drake.viz import save_figure  # noqa: E402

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


def _split(runs, fit_levels):
    fit = [r for r in runs if level_name(r.braking_level) in fit_levels]
    held = [r for r in runs if level_name(r.braking_level) not in fit_levels]
    if not fit:
        raise ValueError(f"no run at the fitting level(s) {sorted(fit_levels)}")
    return fit, held


def _residual_analysis(config, runs, signals):
    """Residual structure per signal, pooled braking-phase laws, per-run sparse regressions."""
    from scooter_drake.diagnosis import residuals as R
    from scooter_drake.diagnosis import sindy as S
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
                S.braking_residual_law(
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
        except (AttributeError, ValueError):
            continue
        table.insert(0, "run_id", run.run_id)
        rows.append(table)
        try:
            terms = S.describe_residuals(run, sim, t_b_sim, total_mass_kg=total_mass)
            terms.insert(0, "run_id", run.run_id)
            sparse.append(terms)
        except (AttributeError, ValueError):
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


def _with_values(config: SimulationConfig, result) -> SimulationConfig:
    out = copy.deepcopy(config)
    for name, value in zip(result.names, result.x, strict=True):
        effect, parameter = name.split(".", 1)
        out.effects.setdefault(effect, {})[parameter] = float(value)
    return out


def diagnose(
    dataset,
    out_dir,
    *,
    model: SimulationConfig,
    fit_levels=("heavy",),
    candidates=None,
    signals=DEFAULT_SIGNALS,
    workers: int = 2,
    max_evaluations: int = 40,
    max_effects: int = 2,
    onset: str = "auto",
    match_speeds: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Diagnosis:
    """Run the whole diagnosis of ``model`` on ``dataset`` and write the report to ``out_dir``.

    Forward selection: every candidate is fitted and ranked; the best significant one is added
    to the model and the remaining candidates are ranked again on top of it, up to
    ``max_effects`` effects or until none is significant. With more than one effect chosen,
    their parameters are then refitted together. ``onset``: ``"metadata"`` aligns the runs at
    their metadata ``t_brake_s`` (a measured lever onset), ``"detect"`` detects the onset from
    the signals and refines it on the model, ``"auto"`` takes the metadata when every run has it.
    ``match_speeds`` sets the model's cruise speed per run to the run's measured one (a nuisance
    of campaigns whose cruise speed scatters; it also hides the cruise-speed change an effect
    such as drag causes, which then shows only in the braking).
    """
    start = time.perf_counter()
    out_dir = Path(out_dir)
    if (out_dir / "report.md").exists() and not overwrite:
        raise FileExistsError(f"{out_dir / 'report.md'} exists: choose another folder")
    if max_effects < 1:
        raise ValueError(f"max_effects = {max_effects}: must be >= 1")
    raw = read_dataset(dataset)
    measured_onsets = _onsets_measured(raw, onset)
    present = [s for s in signals if all(s in r.data for r in raw)]
    runs = [
        prepare_run(r, present, body_cutoff_hz=None, onset_from_metadata=measured_onsets)
        for r in raw
    ]
    fit, held = _split(runs, set(fit_levels))
    noise = NoiseFloor.from_runs(runs, present)
    if not measured_onsets:  # detected onsets: align them once on the base model
        aligner = EffectModel(model, (), None, tuple(fit), noise, tuple(present))
        fit = list(refine_onsets(aligner, fit))
        held = list(refine_onsets(aligner, held)) if held else held
    speed_factor = None
    if match_speeds:
        matcher = EffectModel(model, (), None, tuple(fit), noise, tuple(present))
        matcher.match_speeds(runs)
        speed_factor = dict(matcher._speed_factor)
    remaining = list(candidates or default_candidates())
    tables, chosen = [], []
    augmented = copy.deepcopy(model)
    scores, results_of = None, {}
    while remaining and len(chosen) < max_effects:
        table, round_scores, results = rank_candidates(
            augmented,
            fit,
            held,
            candidates=remaining,
            signals=present,
            noise=noise,
            workers=workers,
            max_evaluations=max_evaluations,
            progress=progress,
            refine=False,
            speed_factor=speed_factor,
        )
        scores = scores or round_scores  # the base model's scores (first round)
        tables.append(table)
        entering = table[table.enters]
        if not len(entering):
            break
        name = entering.iloc[0]["effect"]
        chosen.append(name)
        remaining.remove(name)
        results_of[name] = results[name]
        augmented = _with_values(augmented, results[name])
    joint, deletion, entered = None, None, ()
    if chosen:
        if len(chosen) > 1:
            joint = _joint_refit(model, chosen, augmented, fit, held, noise, present,
                                 max_evaluations, speed_factor)  # fmt: skip
        else:
            joint = results_of[chosen[0]]
        deletion = deletion_tests(model, joint, fit, held, noise, present, scores, speed_factor)
        entered = tuple(chosen)
        kept = [n for n in chosen if deletion.set_index("effect").loc[n, "significant"]]
        if kept and kept != chosen:  # refit what stays
            joint = _joint_refit(model, kept, augmented, fit, held, noise, present,
                                 max_evaluations, speed_factor)  # fmt: skip
        chosen = kept
        augmented = _with_values(model, joint) if chosen else copy.deepcopy(model)
    base_fit, base_held = scores
    cost_signals = [s for s in COST_SIGNALS if s in present]
    paper_runs = [  # filtered, as the paper compares
        prepare_run(r, cost_signals, onset_from_metadata=measured_onsets) for r in raw
    ]
    before = compare(model, paper_runs, signals=cost_signals)
    after = compare(augmented, paper_runs, signals=cost_signals) if chosen else before
    residual_summary, sparse_terms, laws = _residual_analysis(model, runs, present)
    diagnosis = Diagnosis(
        table=tables[0],
        chosen=tuple(chosen),
        augmented=augmented,
        before=before,
        after=after,
        residual_summary=residual_summary,
        sparse_terms=sparse_terms,
        wall_time_s=time.perf_counter() - start,
        tables=tables,
        joint=joint if len(chosen) > 1 else None,
        deletion=deletion,
        entered=entered,
        onsets="measured (metadata t_brake_s)" if measured_onsets else "detected and refined",
        laws=laws,
    )
    _write(diagnosis, out_dir, fit, held, base_fit, base_held, paper_runs, cost_signals)
    return diagnosis


def _joint_refit(model, chosen, augmented, fit, held, noise, signals, max_evaluations,
                 speed_factor=None):  # fmt: skip
    """Refit the chosen effects' parameters together, from the values of the forward steps."""
    start = {f"{name}.{k}": v for name in chosen for k, v in augmented.effects[name].items()}
    parameters = ParameterSet(
        [dataclasses.replace(p, initial=float(start[p.name])) for p in effect_parameters(chosen)]
    )
    joint = EffectModel(model, tuple(chosen), parameters, tuple(fit), noise, tuple(signals))
    joint._speed_factor = dict(speed_factor or {})
    return fit_candidate(joint, tuple(held), max_evaluations=max_evaluations * len(chosen))


def error_table(before: dict, after: dict, fit_levels) -> pd.DataFrame:
    """Before/after per level: Eq. 4-9 total, mean Pearson R, RMS per signal."""
    rows = []
    for label, tables in (("before", before), ("after", after)):
        totals = tables["totals"].set_index("level")["total_eps"]
        agreement = tables["agreement_by_level"]
        for level, total in totals.items():
            level_rows = agreement[agreement.level == level]
            row = {
                "model": label,
                "level": level,
                "runs": "fit" if level in fit_levels else "held-out",
                "Eq. 4-9 total": total,
                "mean Pearson R": level_rows.pearson_r.mean(),
            }
            for r in level_rows.itertuples():
                row[f"RMS {r.signal}"] = r.rms_error
            rows.append(row)
    return pd.DataFrame(rows)


def _plot_residuals(frames_before, frames_after, runs, t_b_sim, signals, path):
    fig, axes = plt.subplots(len(signals), 1, figsize=(8, 1.9 * len(signals)), sharex=True)
    axes = np.atleast_1d(axes)
    run = runs[0]
    t = run.data.time_s - run.t_brake_s
    for axis, signal in zip(axes, signals, strict=True):
        for frames, label, style in ((frames_before, "before", "-"), (frames_after, "after", "--")):
            frame = frames[run.braking_level]
            sim = np.interp(t, frame.time_s - t_b_sim, frame[signal])
            window = (t > -0.5) & (t < 2.0)
            axis.plot(
                t[window], (run.data[signal] - sim)[window], style, linewidth=0.8, label=label
            )
        axis.set_ylabel(f"residual\n{signal}", fontsize=7)
        axis.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"residual measured - simulated, run {run.run_id}")
    axes[-1].set_xlabel("time from braking onset [s]")
    fig.tight_layout()
    save_figure(fig, path)


def _write(d: Diagnosis, out_dir, fit, held, base_fit, base_held, paper_runs, cost_signals):
    out_dir.mkdir(parents=True, exist_ok=True)
    write_frame(d.table.reset_index(), out_dir / "candidates.csv")
    fit_levels = {level_name(r.braking_level) for r in fit}
    errors = error_table(d.before, d.after, fit_levels)
    write_frame(errors, out_dir / "errors_before_after.csv")
    if d.residual_summary is not None:
        write_frame(d.residual_summary, out_dir / "residual_structure.csv")
    if d.sparse_terms is not None:
        write_frame(d.sparse_terms, out_dir / "sparse_regression.csv")
    if d.laws:
        law_rows = [
            {
                "target": law.target,
                "unit": law.unit,
                "terms": " + ".join(law.terms),
                "coefficients": "; ".join(f"{k} = {v:.6g}" for k, v in law.coef.items()),
                "delta_bic": law.delta_bic,
                "significant": law.significant,
                "loro_rmse": law.loro_rmse,
                "residual_rms": law.empty_rmse,
                "samples": law.n,
                "window": law.window,
            }
            for law in d.laws
        ]
        write_frame(pd.DataFrame(law_rows), out_dir / "residual_laws.csv")
    with atomic_write(out_dir / "augmented.yaml") as handle:
        handle.write(
            "# Augmented model from scooter-drake diagnose: effect(s) "
            f"{' + '.join(d.chosen) or 'none'}\n" + dump_config(d.augmented)
        )
    t_b = d.augmented.maneuver.t_brake_s
    _plot_residuals(
        d.before["simulated"], d.after["simulated"], paper_runs, t_b, cost_signals,
        out_dir / "residuals_before_after.png",
    )  # fmt: skip
    lines = [
        "# Diagnosis: what is the model missing?",
        "",
        f"{len(fit)} fitting run(s) ({', '.join(sorted(fit_levels))}), {len(held)} held-out; "
        f"wall time {d.wall_time_s:.0f} s.",
        "",
        f"Base model on the fitting runs: RSS_w/N = {base_fit.rss_w / base_fit.n:.3f} "
        "(1 = residual at the sensor noise level)"
        + (f", held-out {base_held.rss_w / base_held.n:.3f}" if base_held else "")
        + ".",
        "",
        f"Braking onsets: {d.onsets}.",
        "",
        "## Candidates (fitted with the rider gains held at the model's values)",
        "",
        "Significant: delta BIC < -10 on the fitting runs and held-out delta (log-likelihood "
        "ratio on the held-out runs, parameters frozen) < -2.",
        "",
    ]
    entered = d.entered or d.chosen
    for step, table in enumerate(d.tables or [d.table], start=1):
        on_top = " + ".join(entered[: step - 1]) or "the model"
        lines += [
            f"### Step {step}: candidates on top of {on_top}",
            "",
            _markdown(table.reset_index()),
            "",
        ]
    if d.joint is not None:
        values = ", ".join(
            f"{n} = {v:.4g} +/- {e:.2g} {u}"
            for n, v, e, u in zip(d.joint.names, d.joint.x, d.joint.uncertainty, d.joint.units,
                                  strict=True)
        )  # fmt: skip
        lines += [f"Joint refit of {' + '.join(d.chosen)}: {values}.", ""]
    if d.deletion is not None:
        lines += [
            "### Final check: does each entered effect stay?",
            "",
            "The final model against itself without the effect (an effect enters a step when "
            "it is significant, or when it lowers the BIC and explains at least half of the "
            "residual; it stays only if significant here).",
            "",
            _markdown(d.deletion),
            "",
        ]
    lines += [
        f"**Chosen: {' + '.join(d.chosen)}**"
        if d.chosen
        else "**No candidate is significant**: "
        "nothing the library holds is missing at this noise level.",
        "",
        "## Error before and after (paper Eq. 4-9 totals, Pearson R, RMS)",
        "",
        _markdown(errors),
        "",
        "Augmented model: `augmented.yaml` (loadable by `simulate --config`, `tune --model`, "
        "`validate --model`). Residual figure: `residuals_before_after.png`.",
        "",
    ]
    if d.laws:
        lines += [
            "## Data-driven path: what law does each residual follow?",
            "",
            "For effects outside the library: each residual of the base model over the braking "
            "phase, all runs pooled, regressed on every subset of up to three physical terms; "
            "the sparsest subset within one standard error of the best leave-one-run-out "
            "prediction is reported, significant when its BIC (effective sample size) is more "
            "than 10 below that of no term. "
            "Per-run sparse regressions (STLSQ) of the whole records: `sparse_regression.csv`.",
            "",
        ]
        lines += [f"- {law.describe()}" for law in d.laws]
        lines.append("")
    with atomic_write(out_dir / "report.md") as handle:
        handle.write("\n".join(lines))


def _markdown(table: pd.DataFrame) -> str:
    def cell(v):
        if isinstance(v, float | np.floating):
            return f"{v:.3g}"
        return str(v)

    lines = ["| " + " | ".join(map(str, table.columns)) + " |", "|---" * len(table.columns) + "|"]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines)
