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
    NoiseFloor,
    rank_candidates,
)
from scooter_drake.io import atomic_write, write_frame  # noqa: E402
from scooter_drake.runs import read_dataset  # noqa: E402
from scooter_drake.tuning.objective import prepare_run  # noqa: E402
from scooter_drake.tuning.validation import compare, level_name, simulate_levels  # noqa: E402
from scooter_drake.viz import save_figure  # noqa: E402

COST_SIGNALS = (
    "ax_deck_mps2",
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)


@dataclasses.dataclass
class Diagnosis:
    table: pd.DataFrame  # ranked candidates
    chosen: str | None  # the best significant candidate, or None
    augmented: SimulationConfig
    before: dict  # validation tables of the base model
    after: dict  # ... of the augmented model
    residual_summary: pd.DataFrame | None
    sparse_terms: pd.DataFrame | None
    wall_time_s: float


def _split(runs, fit_levels):
    fit = [r for r in runs if level_name(r.braking_level) in fit_levels]
    held = [r for r in runs if level_name(r.braking_level) not in fit_levels]
    if not fit:
        raise ValueError(f"no run at the fitting level(s) {sorted(fit_levels)}")
    return fit, held


def _residual_analysis(config, runs, signals):
    """Residual structure per signal (optional module; None if unavailable)."""
    try:
        from scooter_drake.diagnosis import residuals as R
    except ImportError:
        return None, None
    from scooter_drake.diagram import MakeScooterDiagram

    plant = MakeScooterDiagram(config).plant
    total_mass = plant.CalcTotalMass(plant.CreateDefaultContext())
    frames = simulate_levels(config, [r.braking_level for r in runs], after_s=2.0)
    rows, sparse = [], []
    for run in runs:
        sim = frames[run.braking_level]
        try:
            table = R.residual_report(run, sim, signals, config.maneuver.t_brake_s)
        except (AttributeError, ValueError):
            continue
        table.insert(0, "run_id", run.run_id)
        rows.append(table)
        try:
            from scooter_drake.diagnosis import sindy as S

            terms = S.describe_residuals(
                run, sim, config.maneuver.t_brake_s, total_mass_kg=total_mass
            )
            terms.insert(0, "run_id", run.run_id)
            sparse.append(terms)
        except (ImportError, AttributeError, ValueError):
            pass
    summary = pd.concat(rows, ignore_index=True) if rows else None
    sparse_terms = pd.concat(sparse, ignore_index=True) if sparse else None
    return summary, sparse_terms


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
    overwrite: bool = False,
    progress: bool = True,
) -> Diagnosis:
    """Run the whole diagnosis of ``model`` on ``dataset`` and write the report to ``out_dir``."""
    start = time.perf_counter()
    out_dir = Path(out_dir)
    if (out_dir / "report.md").exists() and not overwrite:
        raise FileExistsError(f"{out_dir / 'report.md'} exists: choose another folder")
    raw = read_dataset(dataset)
    present = [s for s in signals if all(s in r.data for r in raw)]
    runs = [prepare_run(r, present, body_cutoff_hz=None) for r in raw]
    fit, held = _split(runs, set(fit_levels))
    noise = NoiseFloor.from_runs(runs, present)
    table, (base_fit, base_held), results = rank_candidates(
        model,
        fit,
        held,
        candidates=candidates,
        signals=present,
        noise=noise,
        workers=workers,
        max_evaluations=max_evaluations,
        progress=progress,
    )
    significant = table[table.significant]
    chosen = significant.iloc[0]["effect"] if len(significant) else None
    augmented = copy.deepcopy(model)
    if chosen:
        result = results[chosen]
        for name, value in zip(result.names, result.x, strict=True):
            effect, parameter = name.split(".", 1)
            augmented.effects.setdefault(effect, {})[parameter] = float(value)
    cost_signals = [s for s in COST_SIGNALS if s in present]
    paper_runs = [prepare_run(r, cost_signals) for r in raw]  # filtered, as the paper compares
    before = compare(model, paper_runs, signals=cost_signals)
    after = compare(augmented, paper_runs, signals=cost_signals) if chosen else before
    residual_summary, sparse_terms = _residual_analysis(model, runs, present)
    diagnosis = Diagnosis(
        table=table,
        chosen=chosen,
        augmented=augmented,
        before=before,
        after=after,
        residual_summary=residual_summary,
        sparse_terms=sparse_terms,
        wall_time_s=time.perf_counter() - start,
    )
    _write(diagnosis, out_dir, fit, held, base_fit, base_held, paper_runs, cost_signals)
    return diagnosis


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
    with atomic_write(out_dir / "augmented.yaml") as handle:
        handle.write(
            f"# Augmented model from scooter-drake diagnose: effect {d.chosen or 'none'}\n"
            + dump_config(d.augmented)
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
        "## Candidates (fitted with the rider gains held at the model's values)",
        "",
        _markdown(d.table.reset_index()),
        "",
        f"**Chosen: {d.chosen}**"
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
    if d.sparse_terms is not None and len(d.sparse_terms):
        lines += ["## Data-driven path (sparse regression of the residuals)", ""]
        lines += [f"- {row.run_id}: {row.description}" for row in d.sparse_terms.itertuples()
                  if hasattr(row, "description")]  # fmt: skip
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
