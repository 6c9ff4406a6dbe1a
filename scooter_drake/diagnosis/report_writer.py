"""The report folder of ``scooter-drake diagnose``: tables, augmented model, figure, markdown.

:func:`write_report` writes, for a :class:`scooter_drake.diagnosis.report.Diagnosis`:
``candidates.csv``, ``errors_before_after.csv`` (:func:`error_table`),
``residual_structure.csv``, ``sparse_regression.csv``, ``residual_laws.csv`` (when the analysis
gave them), ``augmented.yaml`` (loadable by ``simulate``/``tune``/``validate``),
``residuals_before_after.png``, ``record_residuals.csv`` (the whole-record residual per signal
and phase, before and after, against its floor), ``verdict.json`` (:func:`verdict_record`) and
``report.md``, which opens with the verdict.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from scooter_drake.config import dump_config
from scooter_drake.diagnosis.verdict import ADEQUATE_RATIO
from scooter_drake.io import atomic_write, write_frame
from scooter_drake.schema import level_name
from scooter_drake.viz import save_figure

if TYPE_CHECKING:
    from scooter_drake.diagnosis.report import Diagnosis


def _runs_label(level, fit_levels, held_levels) -> str:
    if level in fit_levels:
        return "fit + held-out" if level in held_levels else "fit"
    return "held-out"


def error_table(before: dict, after: dict, fit_levels, held_levels=()) -> pd.DataFrame:
    """Before/after per level: Eq. 4-9 total, mean Pearson R, RMS per signal; ``runs``: whether
    the level's runs were fitted on, held out, or both (a repetition held out)."""
    rows = []
    for label, tables in (("before", before), ("after", after)):
        totals = tables["totals"].set_index("level")["total_eps"]
        agreement = tables["agreement_by_level"]
        for level, total in totals.items():
            level_rows = agreement[agreement.level == level]
            row = {
                "model": label,
                "level": level,
                "runs": _runs_label(level, fit_levels, held_levels),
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


def write_report(
    d: Diagnosis, out_dir, fit, held, base_fit, base_held, paper_runs, cost_signals
) -> None:
    """Write the report folder of ``d`` to ``out_dir`` (created if needed).

    ``fit``/``held``: the fitting and held-out runs; ``base_fit``/``base_held``: the base
    model's scores on them; ``paper_runs``/``cost_signals``: the filtered runs and signals of
    the before/after comparison (the residual figure shows the first run).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    fit_levels = {level_name(r.braking_level) for r in fit}
    held_levels = {level_name(r.braking_level) for r in held}
    errors = error_table(d.before, d.after, fit_levels, held_levels)
    _write_tables(d, out_dir, errors)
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
    with atomic_write(out_dir / "verdict.json") as handle:
        json.dump(verdict_record(d, errors), handle, indent=2)
        handle.write("\n")
    lines = [
        *_verdict_lines(d),
        *_summary_lines(d, fit, held, fit_levels, base_fit, base_held),
        *_candidate_lines(d),
        *_conclusion_lines(d, errors),
        *_law_lines(d),
    ]
    with atomic_write(out_dir / "report.md") as handle:
        handle.write("\n".join(lines))


def _write_tables(d: Diagnosis, out_dir, errors: pd.DataFrame) -> None:
    """The CSV tables: candidates, errors before/after and what the residual analysis gave."""
    write_frame(d.table.reset_index(), out_dir / "candidates.csv")
    write_frame(errors, out_dir / "errors_before_after.csv")
    if d.residual_summary is not None:
        write_frame(d.residual_summary, out_dir / "residual_structure.csv")
    if d.sparse_terms is not None:
        write_frame(d.sparse_terms, out_dir / "sparse_regression.csv")
    if d.laws:
        write_frame(_law_table(d.laws), out_dir / "residual_laws.csv")
    if d.sensor_check is not None:
        write_frame(d.sensor_check, out_dir / "sensor_check.csv")
    if d.record_before is not None:
        record = d.record_before.assign(model="before")
        if d.record_after is not None:
            record = pd.concat([record, d.record_after.assign(model="after")], ignore_index=True)
        write_frame(record, out_dir / "record_residuals.csv")


def _number(value) -> float | None:
    """A JSON number (None for NaN or infinity)."""
    value = float(value)
    return value if math.isfinite(value) else None


def verdict_record(d: Diagnosis, errors: pd.DataFrame) -> dict:
    """The machine-readable verdict (``verdict.json``): verdict, adequacy, chosen effects with
    their fitted values, the remaining residual over its floor, the candidates rejected, the
    notes of checks passed at a fitted size, the residual laws and the Eq. 4-9 error before and
    after per level."""
    chosen = [
        {"effect": name, "parameters": {k: float(v) for k, v in d.augmented.effects[name].items()}}
        for name in d.chosen
    ]
    laws = [
        {
            "target": law.target,
            "unit": law.unit,
            "terms": list(law.terms),
            "coefficients": [float(law.coef[t]) for t in law.terms],
            "significant": bool(law.significant),
            "interpretation": law.describe(),
        }
        for law in d.laws
    ]
    error = {}
    for row in errors.to_dict("records"):
        level = error.setdefault(row["level"], {"runs": row["runs"]})
        level[f"eq4_9_total_{row['model']}"] = _number(row["Eq. 4-9 total"])
    return {
        "verdict": d.verdict,
        "adequate": bool(d.adequate),
        "chosen": chosen,
        "remaining_residual_over_floor": _number(d.remaining_over_floor),
        "residual_over_floor_before": _number(d.before_over_floor),
        "worst_signal": d.worst[0],
        "worst_phase": d.worst[1],
        "rejected": list(d.rejected),
        "notes": list(d.notes),
        "laws": laws,
        "error_by_level": error,
        "model": d.model_choice,
        "law_effect": _law_effect_record(d),
    }


def _law_effect_record(d: Diagnosis) -> dict | None:
    """The force law turned into ``residual_force`` and fitted in closed loop (None: none)."""
    loop = d.law_loop
    if loop is None:
        return {"closed": False, "reason": d.law_loop_note} if d.law_loop_note else None
    return {
        "closed": True,
        "effect": "residual_force",
        "terms": list(loop.terms),
        "coefficients": [float(loop.coefficients[t]) for t in loop.terms],
        "units": [loop.units[t] for t in loop.terms],
        "law_coefficients": [float(loop.start[t]) for t in loop.terms],
        "height_fraction": float(loop.height_fraction),
        "fit_error_drop_percent": _number(loop.fit_drop_percent),
        "held_out_error_drop_percent": _number(loop.held_drop_percent),
        "interpretation": loop.describe(),
    }


def _verdict_lines(d: Diagnosis) -> list[str]:
    """The report's opening: the verdict in words, and the evidence it rests on."""
    ratio, (signal, phase) = d.remaining_over_floor, d.worst
    where = f"{signal} in the {phase}" if signal else "no phase with enough samples"
    chosen = " + ".join(d.chosen)
    if d.verdict == "explained":
        text = (
            f"**Verdict: explained** by {chosen}: the augmented model's whole-record residual is "
            f"at its floor (worst: {where}, {ratio:.2f} x the floor)."
        )
    elif d.verdict == "partly_explained":
        text = (
            f"**Verdict: partly explained.** {chosen} explains part of the residual, but the "
            f"augmented model is still {ratio:.1f} x its floor ({where}): an effect outside "
            "the library remains. Its fitted values are those of a model that still misses "
            "that effect, which biases them beyond their stated uncertainty (calibration "
            "without the discrepancy, Brynjarsdottir & O'Hagan 2014): read them as sizes "
            "under this model, not as measurements."
        )
    elif d.adequate:
        text = (
            "**Verdict: nothing found.** No candidate is significant, and none is needed: the "
            f"model's whole-record residual is at its floor (worst: {where}, {ratio:.2f} x)."
        )
    else:
        text = (
            "**Verdict: nothing found in the library.** No library effect explains the "
            f"residual, which is {ratio:.1f} x its floor ({where}): something the library does "
            "not hold is missing."
        )
    lines = ["# Diagnosis: what is the model missing?", "", text, ""]
    lines += [
        f"Model diagnosed: {d.model_choice}.",
        "",
        f"Floor: the larger of each run's sensor noise and the scatter between repetitions; "
        f"adequate when every signal and phase of the whole record is within "
        f"{ADEQUATE_RATIO:g} x its floor (base model: {d.before_over_floor:.2f} x).",
        "",
    ]
    if d.law_loop is not None:
        lines += [
            "What the library lacks, as a law: " + d.law_loop.law.describe(),
            "",
            "Turned into an effect: " + d.law_loop.describe() + ".",
            "",
        ]
        if d.chosen and d.joint_fit is not None:
            # each against the base model scored the same way (window or whole record)
            law = 100 * (1 - d.law_loop.fit_after.rss_w / d.law_loop.fit_before.rss_w)
            rows = d.table.set_index("effect")
            chosen = float(rows.loc[d.chosen[0], "fit error drop [%]"])
            better = "better" if law > chosen else "worse"
            lines += [
                f"The law on the base model fits the fitting runs {better} than "
                f"{d.chosen[0]} (error drop {law:.0f} % against {chosen:.0f} %)"
                + ("; the chosen effect may stand in for it." if better == "better" else "."),
                "",
            ]
    elif d.law_loop_note:
        lines += [f"No law closes the loop: {d.law_loop_note}.", ""]
    for r in d.rejected:
        lines.append(f"- {r['effect']} rejected, {r['reason']}: {r['detail']}.")
    lines += [f"- {note}." for note in d.notes]
    if d.rejected or d.notes:
        lines.append("")
    if d.record_after is not None and not d.adequate:
        above = d.record_after[(d.record_after.ratio > ADEQUATE_RATIO)]
        cells = ", ".join(f"{r.signal} {r.phase} ({r.ratio:.1f} x)" for r in above.itertuples())
        lines += [f"Where the residual stays above its floor: {cells}.", ""]
    return lines


def _law_table(laws) -> pd.DataFrame:
    """One row per pooled residual law (:class:`scooter_drake.diagnosis.sindy.ResidualLaw`)."""
    return pd.DataFrame(
        [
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
            for law in laws
        ]
    )


def _summary_lines(d: Diagnosis, fit, held, fit_levels, base_fit, base_held) -> list[str]:
    """Runs, wall time, the base model's weighted residual and the onsets."""
    return [
        "## Data and base model",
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
    ]


def _candidate_lines(d: Diagnosis) -> list[str]:
    """The ranked candidates of every forward step, the joint refit and the deletion check."""
    lines = [
        "## Candidates (fitted with the rider gains held at the model's values)",
        "",
        "Significant: delta BIC < -10 on the fitting runs and held-out delta (log-likelihood "
        "ratio on the held-out runs, parameters frozen) < -2. Ranked by delta BIC per "
        "sample: the candidates are fitted on different samples (the braking window, the "
        "record to the onset or through the braking), and a delta BIC grows with its samples. "
        "Screened: a one-parameter candidate not fitted because the quadratic through its "
        "fit's first three points predicts, anywhere in its search range, a drop of -2 ln L "
        "below half its BIC penalty ln N_eff (it stays at its neutral value).",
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
    if d.sensor_check is not None:
        lines += [
            "### Do the sensors agree? The chosen effect refitted on each sensor alone",
            "",
            "A right model gives the same values from any sensor. A group disagrees when its "
            "own fit is significant (delta BIC < -10), its data reject the all-signal values "
            "(its -2 ln L there exceeds that at its own values by more than 10) and a "
            "parameter is more than 10 % apart; it is named above the tables.",
            "",
            _markdown(d.sensor_check),
            "",
        ]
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
    return lines


def _conclusion_lines(d: Diagnosis, errors: pd.DataFrame) -> list[str]:
    """The effects chosen, the error table before and after, where the outputs are."""
    return [
        f"**Chosen: {' + '.join(d.chosen)}** (verdict: {d.verdict.replace('_', ' ')})"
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


def _law_lines(d: Diagnosis) -> list[str]:
    """The data-driven path: the pooled law of each residual (none without laws)."""
    if not d.laws:
        return []
    return [
        "## Data-driven path: what law does each residual follow?",
        "",
        "For effects outside the library: each residual of the base model over the braking "
        "phase, all runs pooled, regressed on every subset of up to three physical terms; "
        "the sparsest subset within one standard error of the best leave-one-run-out "
        "prediction is reported, significant when its BIC (effective sample size) is more "
        "than 10 below that of no term. "
        "Per-run sparse regressions (STLSQ) of the whole records: `sparse_regression.csv`.",
        "",
        *(f"- {law.describe()}" for law in d.laws),
        "",
    ]


def _markdown(table: pd.DataFrame) -> str:
    def cell(v):
        if isinstance(v, float | np.floating):
            return f"{v:.3g}"
        return str(v)

    lines = ["| " + " | ".join(map(str, table.columns)) + " |", "|---" * len(table.columns) + "|"]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines)
