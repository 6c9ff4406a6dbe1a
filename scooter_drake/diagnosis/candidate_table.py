"""The ranked table of a forward-selection step: each fitted candidate against the base model
scored the same way (:mod:`~scooter_drake.diagnosis.attribution` fits them and states the
criteria: delta BIC, the held-out log-likelihood ratio, the entry rule).

It reads fitted results only (no simulation), so the fits on the workers use the same rule
(:func:`table_row`) to decide what to return with a candidate that enters.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pandas as pd

from scooter_drake.diagnosis.likelihood import ResidualScore

if TYPE_CHECKING:
    from scooter_drake.diagnosis.attribution import CandidateResult

BIC_THRESHOLD = 10.0
HELD_OUT_THRESHOLD = 2.0
ENTRY_DROP_PERCENT = 50.0
#: The fit mode of the braking window (restarted from the cruise): see :func:`fit_mode`.
WINDOW = (False, False)


def fit_mode(model) -> tuple:
    """(whole record, through the braking) of an EffectModel or a CandidateResult: a candidate
    is compared with the base model scored on the same samples."""
    return bool(model.record), bool(model.through_braking)


def parameter_text(r: CandidateResult) -> str:
    """``name = value +/- sd unit, ...`` of a fitted candidate; a screened one's start."""
    if r.screened:
        return ", ".join(f"{n.split('.', 1)[1]} = {v:.4g} {u} (not fitted: screened, predicted "
                         f"drop of -2 ln L {r.predicted_drop:.2g})"
                         for n, v, u in zip(r.names, r.x, r.units, strict=True))  # fmt: skip
    if r.no_deviations:  # a candidate the forward selection did not take (_fit_one)
        return ", ".join(f"{n.split('.', 1)[1]} = {v:.4g} {u}"
                         for n, v, u in zip(r.names, r.x, r.units, strict=True)) + (
            " (no deviation: not taken)")  # fmt: skip
    return ", ".join(
        f"{n.split('.', 1)[1]} = {v:.4g} +/- {s:.2g} {u}"
        for n, v, s, u in zip(r.names, r.x, r.uncertainty, r.units, strict=True)
    )


def held_out_delta(candidate: ResidualScore, base: ResidualScore) -> float:
    """Log-likelihood ratio of a candidate against the base model on runs it was not fitted on
    (nothing fitted there: no penalty), counted in the candidate's effective samples."""
    return candidate.n_eff * (candidate.objective - base.objective)


def candidate_table(results, base_scores: dict):
    """Ranked table: error drop, BIC difference, held-out change, significance; each candidate
    against the base model scored the same way (``base_scores``: :func:`fit_mode` -> (fitting,
    held-out) scores, :func:`rank_candidates`).

    Each comparison (base vs candidate) counts the effective samples of the candidate's own
    residual: under the hypothesis that the candidate is the true model its residual is the
    noise, whose autocorrelation sets N_eff. (The base residual's autocorrelation is that of the
    very structure the effect explains, and would make every effect look insignificant.)

    The rank is by ``delta BIC per sample`` (the delta BIC over the N samples it is taken on),
    not by delta BIC: the candidates are fitted on different samples (:func:`fit_mode`: the
    braking window, the record to the onset, the record through the braking), and a delta BIC
    grows with the samples it is taken on, so a road friction level that removed 2 % of the
    residual of a long record outranked a brake lag that removed 96 % of the braking window's.
    Per sample, it is a log-likelihood ratio per datum (the rate at which evidence accrues,
    its expectation the Kullback-Leibler rate), comparable across samples of any length. Within
    one fit mode N is the same for every candidate and the order is the delta BIC's. Whether a
    candidate is significant is still its delta BIC's (and the held-out test's).
    """
    rows = [table_row(r, *base_scores[fit_mode(r)]) for r in results]
    # the name breaks ties (equal drops of 0), whatever order the fits finished in
    table = pd.DataFrame(rows).sort_values(
        ["delta BIC per sample", "delta BIC", "effect"], kind="stable"
    )
    table = table.reset_index(drop=True)
    table.index = table.index + 1
    table.index.name = "rank"
    return table


def table_row(r: CandidateResult, base_fit: ResidualScore, base_held) -> dict:
    """The row of ``r`` in :func:`candidate_table`, against the base model's fitting and
    held-out (or None) scores in its fit mode."""
    k = len(r.x)
    n_eff = r.fit.n_eff
    bic_base = base_fit.bic(0, n_eff)
    bic = r.fit.bic(k, n_eff)
    row = {
        "effect": r.name,
        "parameters": parameter_text(r),
        "fit RSS_w/N": r.fit.rss_w / r.fit.n,
        "fit error drop [%]": 100 * (1 - r.fit.rss_w / base_fit.rss_w),
        "delta BIC": bic - bic_base,
        "delta BIC per sample": (bic - bic_base) / r.fit.n,
        "evaluations": r.evaluations,
        "screened": r.screened,
    }
    held_ok = True
    if base_held is not None and r.held_out is not None:
        row["held-out RSS_w/N"] = r.held_out.rss_w / r.held_out.n
        row["held-out error drop [%]"] = 100 * (1 - r.held_out.rss_w / base_held.rss_w)
        # nothing is fitted on the held-out runs: the log-likelihood ratio, no penalty
        row["held-out delta"] = held_out_delta(r.held_out, base_held)
        held_ok = row["held-out delta"] < -HELD_OUT_THRESHOLD
    row["significant"] = bool(row["delta BIC"] < -BIC_THRESHOLD and held_ok)
    # forward selection lets a candidate in that explains most of the residual even when
    # another missing effect's structure in its residual weakens its evidence; whether it
    # stays is decided by the deletion test of the final model (:func:`deletion_tests`)
    row["enters"] = bool(
        row["significant"]
        or (row["delta BIC"] < 0.0 and row["fit error drop [%]"] >= ENTRY_DROP_PERCENT)
    )
    return row
