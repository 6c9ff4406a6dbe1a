"""The whole record as evidence for and against each candidate of the forward selection.

:class:`Evidence` holds the floors of a campaign (:mod:`scooter_drake.diagnosis.verdict`) and
the whole-record residual table of the model the selection stands on. A candidate that enters
a forward step is accepted only when its fitted parameters are physically plausible, its
force has the form of the residual's force law, adding it refutes no phase of the record, and
it explains a good part of the residual of at least one phase (``unsupported`` else);
otherwise it is rejected with the reason, and the next entering candidate of the step is tried.

The form test is the fault-signature match of model-based fault isolation (Gertler 1998,
Isermann 2006) on the equation error. An effect that declares the terms of the force it adds
(``Effect.force_law_terms``: ``v^2`` for drag) is rejected when the base model's residual
force law (:mod:`~scooter_drake.diagnosis.laws`, the braking phase) is significant, holds
none of them (other than a constant), and the law made of the effect's terms (and the law's
constant, when it has one: a sensor bias or a lever-level offset of the run) fits the
residual worse by more than ``LAW_BIC_THRESHOLD`` in BIC. A viscous force -3 v outside the
library was fitted as a drag area of 0.95 m^2, significant, plausible and refuting no phase;
its law is ``v``, and ``v^2`` fits the residual clearly worse.

The form alone assumes one missing effect: that the braking law is the effect's force. Under a
structurally different truth the braking residual is mostly another fault's (the compliant
lumbar rider's own motion: ``1 + brake + slip_front*Fz_front``), and a right drag area fitted
on the record before the onset (0.6256 m^2 for 0.6) was rejected because its 17 N at cruise
are not what that law is made of. So an effect whose force is declared by its size
(``Effect.force_law_coefficients``) is rejected only when, in addition, its force at the fitted
size makes the law's fit of the residual worse by more than ``LAW_BIC_THRESHOLD``
(:meth:`~scooter_drake.diagnosis.laws.ResidualLaw.fixed_force_gap`): the viscous force's
``v`` law cannot absorb a 0.95 m^2 drag's ``v^2`` taken off it, while a drag that is there
only leaves the rest of the law once it is taken off. Rolling resistance declares no
form: a constant in the law also stands for the runs' sensor biases and lever levels, and
under scatter the law of an injected rolling resistance came out ``v``.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.laws import LAW_BIC_THRESHOLD
from scooter_drake.diagnosis.verdict import (
    MIN_EXPLAINED_FRACTION,
    Floors,
    implausible_values,
    make_floors,
    record_residuals,
    refutation,
    simulate_records,
    support,
    verdict_of,
)
from scooter_drake.effects import registry


def with_values(config: SimulationConfig, result) -> SimulationConfig:
    """``config`` with the fitted effect parameters of ``result`` (a CandidateResult)."""
    out = copy.deepcopy(config)
    for name, value in zip(result.names, result.x, strict=True):
        effect, parameter = name.split(".", 1)
        out.effects.setdefault(effect, {})[parameter] = float(value)
    return out


def _effect_values(name: str, result) -> dict:
    """The fitted parameter values of effect ``name`` in ``result`` (empty without one)."""
    if result is None:
        return {}
    return {
        n.split(".", 1)[1]: float(v)
        for n, v in zip(result.names, result.x, strict=True)
        if n.split(".", 1)[0] == name
    }


@dataclasses.dataclass
class Evidence:
    """Floors, the current model's whole-record residuals, and the candidates rejected."""

    runs: list  # PreparedRun, every run of the campaign (unfiltered)
    signals: list
    speed_factor: dict | None
    floors: Floors
    before: pd.DataFrame  # whole-record residual table of the base model
    current: pd.DataFrame  # ... of the model the selection stands on
    rejected: list = dataclasses.field(default_factory=list)  # dicts, see :meth:`check`
    executor: object = None  # the runs' simulations run in parallel on it (None: in process)
    force_law: object = None  # laws.ResidualLaw of the base model's residual force (or None)
    notes: list = dataclasses.field(default_factory=list)  # form tests passed at the size

    @classmethod
    def of(cls, model: SimulationConfig, runs, signals, noise, speed_factor, executor=None):
        """The evidence of a campaign, with the whole-record table of the base ``model``."""
        frames = simulate_records(model, runs, speed_factor, executor)
        floors = make_floors(frames, runs, signals, noise)
        table = record_residuals(frames, runs, signals, floors)
        return cls(list(runs), list(signals), speed_factor, floors, table, table, [], executor)

    def table(self, config: SimulationConfig) -> pd.DataFrame:
        """Whole-record residual table of ``config``."""
        frames = simulate_records(config, self.runs, self.speed_factor, self.executor)
        return record_residuals(frames, self.runs, self.signals, self.floors)

    def check(self, name: str, result, on_top: SimulationConfig) -> pd.DataFrame | None:
        """The whole-record table of ``on_top`` with candidate ``name`` at its fitted values,
        or None (recorded in :attr:`rejected`) when it is implausible or refuted."""
        implausible = implausible_values(result)
        if implausible:
            self.rejected.append(
                {"effect": name, "reason": "implausible", "detail": "; ".join(implausible)}
            )
            return None
        conflict = self.form_conflict(name, result)
        if conflict:
            self.rejected.append({"effect": name, "reason": "of another form", "detail": conflict})
            return None
        table = self.table(with_values(on_top, result))
        worse = refutation(table, self.current)
        if len(worse):
            worse = worse.sort_values("rise_in_floor_variances", ascending=False)
            detail = "; ".join(
                f"{r.signal} in the {r.phase}: residual {r.ratio_without:.2f} -> {r.ratio:.2f} "
                f"x its floor (+{r.rise_in_floor_variances:.1f} floor variances)"
                for r in worse.head(3).itertuples()
            ) + (f"; and {len(worse) - 3} more" if len(worse) > 3 else "")
            self.rejected.append({"effect": name, "reason": "refuted", "detail": detail})
            return None
        unsupported = self.unsupported(table)
        if unsupported:
            self.rejected.append({"effect": name, "reason": "unsupported", "detail": unsupported})
            return None
        return table

    def unsupported(self, table: pd.DataFrame) -> str | None:
        """Why the record does not support a candidate whose whole-record table is ``table``
        (None: it removes at least MIN_EXPLAINED_FRACTION of the excess residual of one
        (signal, phase) above its floor; :func:`~scooter_drake.diagnosis.verdict.support`)."""
        fraction, signal, phase, before, after = support(table, self.current)
        if fraction >= MIN_EXPLAINED_FRACTION:
            return None
        if not signal:
            return "every signal and phase is at its floor without it: nothing to explain"
        return (
            f"it explains at most {100 * max(fraction, 0.0):.0f} % of the residual above the "
            f"floor of any signal and phase ({signal} in the {phase}: {before:.2f} -> "
            f"{after:.2f} x its floor); at least {100 * MIN_EXPLAINED_FRACTION:.0f} % needed"
        )

    def form_conflict(self, name: str, result=None) -> str | None:
        """Why effect ``name``'s force does not have the form of :attr:`force_law` (None: it
        has, it declares no form, there is no significant law, or the effect's force at its
        fitted size in ``result`` (a CandidateResult) leaves the law's fit as good as it was);
        module docstring."""
        effect = registry()[name]
        law, form = self.force_law, effect.force_law_terms
        if law is None or not form or not law.significant:
            return None
        if (set(form) - {"1"}) & set(law.terms):  # the law holds the form (and more)
            return None
        # The law's constant stays beside the form: a per-run accelerometer bias and a lever
        # level off its nominal value read as a constant force in the braking too; so a
        # constant in the law is no evidence for an effect of the form "1", which is tested
        # as the law "1" against the law's other terms.
        tested = (("1",) if "1" in law.terms and "1" not in form else ()) + tuple(form)
        gap = law.form_gap(tested)  # inf: the form was not tried, no evidence against it
        if not math.isfinite(gap) or gap <= LAW_BIC_THRESHOLD:
            return None
        values = _effect_values(name, result)
        worse = law.fixed_force_gap(effect.force_law_coefficients(values)) if values else math.inf
        text = (
            f"the base model's residual force follows {' + '.join(law.terms)} in the braking "
            f"phase; a law of {name}'s form ({' + '.join(tested)}) fits it worse by delta BIC "
            f"{gap:.0f}"
        )
        if worse <= LAW_BIC_THRESHOLD:  # its force at its size agrees with the braking law
            kept = f"{name} kept by the form test at its fitted size: {text}, but its force"
            self.notes.append(f"{kept} taken off the residual changes that fit by {worse:.0f}")
            return None
        if math.isfinite(worse):
            text += f", and its force at its fitted size worsens that law by {worse:.0f}"
        return text

    def verdict(self, chosen, final: SimulationConfig):
        """(verdict, adequate, remaining over floor, worst signal, worst phase, final table)."""
        after = self.table(final) if chosen else self.before
        return (*verdict_of(chosen, after), after)
