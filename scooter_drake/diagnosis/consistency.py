"""Do the sensors agree on a chosen effect's size? The effect refitted on each sensor alone.

A model that is right gives the same parameters from any subset of the data, within their
errors; a model that misses something gives parameters that depend on which data they are
fitted to, because each subset's share of the discrepancy pulls them its own way
(Brynjarsdottir & O'Hagan, Inverse Problems 30 (2014) 114007; parameter consistency across
data subsets as a test of a model, Ljung, *System Identification*, 1999, section 16.6).

Here the chosen effect is refitted on each sensor group the diagnosis used (the wheel speeds,
the deck accelerometer, the body gyroscopes), with the fit and significance of the candidate
table. A group disagrees when its own fit is significant (delta BIC < -10) and its data reject
the all-signal values: its -2 ln L at them exceeds that at its own values by more than 10 (the
candidate table's threshold), with some parameter apart by more than :data:`MARGIN`. The test
is a likelihood ratio, not a distance in deviations, because a group's own fit can be poor: on
the controlled rig (the model right, a brake lag of 40 + 80 ms) the deck accelerometer alone
stopped at 20 + 140 ms with deviations of 7-9 ms, yet its -2 ln L is 44 *lower* at the
all-signal values (40 + 80 ms) than at its own: it does not reject them. Under the
compliant-lumbar rider truth (brake lag 40 + 80 ms) the all-signal fit is 9.7 + 98 ms; the
wheel speeds alone give 48.8 + 77.8 ms and reject it by 33, the deck accelerometer alone
57 + 99 ms, rejecting it by 22 (docs/results/diagnosis-proofs.md, session 13).

Only effects fitted on the braking window are checked (a refit there is a few dozen window
simulations); a whole-record refit per sensor would cost as much as the candidate's own fit.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from scooter_drake.diagnosis.attribution import (
    BIC_THRESHOLD,
    EffectModel,
    _fit_one,
    effect_parameters,
)
from scooter_drake.schema import BODY_SIGNALS, DECK_SIGNALS, WHEEL_SIGNALS

SENSOR_GROUPS = (
    ("wheel speeds", WHEEL_SIGNALS),
    ("deck accelerometer", DECK_SIGNALS),
    ("body gyroscopes", BODY_SIGNALS),
)
MARGIN = 0.10  # relative difference (to the all-signal value) a disagreement must exceed


def group_models(base, name: str, runs, noise, signals, speed_factor) -> list:
    """(group label, effect model on the group's signals, plain model on them) for each
    sensor group holding some but not all of ``signals``."""
    out = []
    for label, group in SENSOR_GROUPS:
        subset = tuple(s for s in signals if s in group)
        if not subset or len(subset) == len(signals):
            continue
        model = EffectModel(base, (name,), effect_parameters([name]), tuple(runs), noise, subset)
        model.speed_factor = dict(speed_factor or {})
        plain = model.plain_as(model.record, model.through_braking)
        out.append((label, model, plain))
    return out


def check(base, joint, runs, noise, signals, speed_factor, executor, max_evaluations):
    """(table, notes) of the one chosen effect of ``joint`` (a CandidateResult fitted on the
    braking window) refitted on each sensor group; (None, []) when there is nothing to check."""
    if joint is None or "+" in joint.name or joint.record:
        return None, []
    models = group_models(base, joint.name, runs, noise, signals, speed_factor)
    if not models:
        return None, []
    first = models[0][1].prepare(runs)  # cruise states computed once, here, not per worker
    bases = []
    for _, model, plain in models:  # the same runs and lead: the same cruise states
        model.share_cruise_states(first)
        plain.share_cruise_states(first)
        bases.append(plain.score_at(np.zeros(0)))
        model.share_cells(plain)
    results = executor.map(_fit_one, [(model, (), max_evaluations, None) for _, model, _ in models])
    rows, notes = [], []
    for (label, model, _), base_score, r in zip(models, bases, results, strict=True):
        k, n_eff = len(r.x), r.fit.n_eff
        rejects = n_eff * (model.score_at(joint.x).objective - r.fit.objective)
        row = {
            "sensors": label,
            "signals": ", ".join(model.signals),
            "delta BIC": r.fit.bic(k, n_eff) - base_score.bic(0, n_eff),
            "rejects the all-signal values by": rejects,
        }
        row["significant"] = bool(row["delta BIC"] < -BIC_THRESHOLD)
        rejected = disagrees(row["delta BIC"], rejects)
        note = disagreements(joint, r, label, rejects) if rejected else []
        row["disagrees"] = bool(note)  # rejected, and some parameter apart by MARGIN
        for n, v, sd, u in zip(r.names, r.x, r.uncertainty, r.units, strict=True):
            row[f"{n.split('.', 1)[1]} [{u}]"] = f"{v:.4g} +/- {sd:.2g}"
        rows.append(row)
        notes += note
    return pd.DataFrame(rows), notes


def disagrees(delta_bic: float, rejects: float) -> bool:
    """A sensor group disagrees when its own fit is significant and its data reject the
    all-signal values by more than the candidate table's threshold (module docstring)."""
    return bool(delta_bic < -BIC_THRESHOLD and rejects > BIC_THRESHOLD)


def disagreements(joint, group, label: str, rejects: float) -> list[str]:
    """The note on a sensor group whose data reject the all-signal values of ``joint`` by
    ``rejects`` (-2 ln L) in favour of its own fit ``group``: the parameters apart by more
    than :data:`MARGIN` (none: no note; a precise sensor's small shift is no disagreement)."""
    apart = [
        f"{name.split('.', 1)[1]} {a:.4g} from all signals, {b:.4g} {unit} from the {label}"
        for name, a, b, unit in zip(joint.names, joint.x, group.x, joint.units, strict=True)
        if abs(b - a) > MARGIN * abs(a)
    ]
    if not apart:
        return []
    return [
        f"{joint.name}: the data of the {label} alone reject the values fitted on all "
        f"signals (by "
        f"{rejects:.0f} in -2 ln L): {'; '.join(apart)}. The sensors disagree: the model "
        "misses something they see differently, and the values are not measurements"
    ]
