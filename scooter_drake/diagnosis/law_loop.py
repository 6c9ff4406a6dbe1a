"""Closing the loop on a residual law: the law as a force in the model, fitted in simulation.

A pooled force law of the residual (:func:`~scooter_drake.diagnosis.laws.best_subset_residual_law`,
e.g. ``F = -5.1 * brake*v [N per m/s]``) describes what the model lacks from one pass of
residuals. Whether it *is* what the model lacks is decided in the closed-loop simulator, as for a
library effect (:mod:`scooter_drake.diagnosis.attribution`): :func:`close_law_loop` puts the law
into the model as the generic effect ``residual_force``
(:mod:`scooter_drake.effects.residual_force`) with only the law's terms as free parameters,
starting from the law's coefficients, fits them with
:func:`~scooter_drake.diagnosis.attribution.fit_candidate` (BOBYQA on RSS_w / N of the fitting
runs) and scores the noise-weighted residual sum of squares RSS_w of the base model and of the
model with the fitted law on the fitting and on the held-out runs.

Search range. Each coefficient c of the law is searched in ``c -/+ search_span |c|`` (default
2: from the opposite sign to three times the law's value) within the effect's bounds: the law is
an estimate of the size, and BOBYQA's first steps are a quarter of the range, so a range around
the estimate converges in a few tens of simulations where the effect's generic bounds
(+/-100 N s/m for a speed term, 700 N at 7 m/s) would spend them far away.

Where the force acts. A law says how large the missing force is, not where it acts; the effect
puts it at the rider's centre-of-mass height by default (``height_fraction`` 1), or at a given
fraction of it, or fits that fraction too (``fit_height``). It matters where a wheel slides:
the force's pitching moment shifts the wheel loads and a sliding tyre's friction follows its
load. On the rig's heavy stop (rear wheel locked) a truth-only force -5 S_b v [N] acting at the
deck's pitch axis is fitted as -2.7 N s/m at the CoM height (the locked wheel's lost load takes
the rest), and as -5.0 N s/m at a fitted height of 0 (tests/test_law_loop.py).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import numpy as np

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.attribution import (
    CandidateResult,
    EffectModel,
    NoiseFloor,
    ResidualScore,
    effect_parameters,
    fit_candidate,
)
from scooter_drake.diagnosis.laws import ResidualLaw
from scooter_drake.effects import registry
from scooter_drake.effects.residual_force import HEIGHT_PARAMETER, TERM_PARAMETERS
from scooter_drake.parameters import ParameterSet

__all__ = ["EFFECT", "LawLoopResult", "close_law_loop", "law_refusal"]

#: The effect a law is turned into.
EFFECT = "residual_force"


def _drop_percent(before: ResidualScore | None, after: ResidualScore | None) -> float:
    if before is None or after is None:
        return float("nan")
    return 100.0 * (1.0 - after.rss_w / before.rss_w)


@dataclasses.dataclass
class LawLoopResult:
    """A law fitted in closed loop: its coefficients, the augmented model and the error.

    ``start`` and ``coefficients`` map each law term to its coefficient [``units[term]``]:
    the law's and the closed-loop fit's. Scores are RSS_w of the base model (``*_before``)
    and of the model with the fitted law (``*_after``), on the fitting and the held-out runs
    (None without held-out runs).
    """

    law: ResidualLaw
    terms: tuple
    start: dict
    coefficients: dict
    units: dict
    augmented: SimulationConfig
    fit_before: ResidualScore
    fit_after: ResidualScore
    held_before: ResidualScore | None
    held_after: ResidualScore | None
    candidate: CandidateResult
    height_fraction: float = 1.0  # where the force acts / the rider's CoM height [-]

    @property
    def fit_drop_percent(self) -> float:
        """Drop of RSS_w on the fitting runs [%]."""
        return _drop_percent(self.fit_before, self.fit_after)

    @property
    def held_drop_percent(self) -> float:
        """Drop of RSS_w on the held-out runs [%] (nan without held-out runs)."""
        return _drop_percent(self.held_before, self.held_after)

    def describe(self) -> str:
        parts = [
            f"{term} {self.coefficients[term]:.3g} {self.units[term]} (law {self.start[term]:.3g})"
            for term in self.terms
        ]
        text = f"{EFFECT} fitted in closed loop: " + ", ".join(parts)
        text += f", acting at {self.height_fraction:.2g} x the rider's CoM height"
        text += f"; RSS_w drop {self.fit_drop_percent:.1f} % on the fitting runs"
        if self.held_after is not None:
            text += f", {self.held_drop_percent:.1f} % on the held-out runs"
        return text


def law_refusal(law: ResidualLaw) -> str | None:
    """Why ``law`` cannot be turned into ``residual_force`` (None when it can)."""
    if law.unit != "N":
        return f"{law.target}: a law in {law.unit!r}, not a force [N]"
    if not law.significant:
        return f"{law.target}: not significant (delta BIC {law.delta_bic:.1f}): nothing to close"
    outside = [t for t in law.terms if t not in TERM_PARAMETERS]
    if outside:
        return (
            f"{law.target}: term(s) {outside} outside the vocabulary of {EFFECT} "
            f"({', '.join(TERM_PARAMETERS)})"
        )
    return None


def _search_parameters(law: ResidualLaw, search_span: float, height: float | None):
    """The law's coefficients as the free parameters, each from the law's value, searched in
    ``c -/+ search_span |c|`` within the effect's bounds (and the height from ``height``, when
    it is fitted)."""
    by_name = {p.name: p for p in effect_parameters([EFFECT])}
    params = []
    if height is not None:
        params.append(dataclasses.replace(by_name[f"{EFFECT}.{HEIGHT_PARAMETER}"], initial=height))
    for term in law.terms:
        p = by_name[f"{EFFECT}.{TERM_PARAMETERS[term][0]}"]
        c = float(np.clip(law.coef[term], p.lower, p.upper))
        lower, upper = p.lower, p.upper
        if search_span > 0 and c != 0.0:
            lower = max(p.lower, c - search_span * abs(c))
            upper = min(p.upper, c + search_span * abs(c))
        params.append(dataclasses.replace(p, initial=c, lower=lower, upper=upper))
    return ParameterSet(params)


def _with_effect(base_config: SimulationConfig, height, names=(), x=()) -> SimulationConfig:
    """``base_config`` with ``residual_force`` at ``height`` (None: as it is there, else the
    default) and the values ``x`` of the parameters ``names`` (``<effect>.<parameter>``), the
    other coefficients as they are there (else neutral)."""
    config = copy.deepcopy(base_config)
    values = {**registry()[EFFECT].defaults(), **(config.effects or {}).get(EFFECT, {})}
    if height is not None:
        values[HEIGHT_PARAMETER] = float(height)
    values.update({name.split(".", 1)[1]: float(v) for name, v in zip(names, x, strict=True)})
    config.effects = {**(config.effects or {}), EFFECT: values}
    return config


def close_law_loop(
    law: ResidualLaw,
    base_config: SimulationConfig,
    fit_runs,
    held_runs,
    noise: NoiseFloor,
    signals: Sequence[str],
    *,
    speed_factor: dict | None = None,
    max_evaluations: int = 40,
    search_span: float = 2.0,
    height_fraction: float | None = None,
    fit_height: bool = False,
    executor=None,
    cruise_states: dict | None = None,
) -> LawLoopResult | None:
    """Turn a significant force law into ``residual_force``, fit it in closed loop, score it.

    Parameters
    ----------
    law : ResidualLaw
        A significant force law [N] whose terms are in the effect's vocabulary
        (:data:`~scooter_drake.effects.residual_force.TERM_PARAMETERS`).
    base_config : SimulationConfig
        The model the law's residual is of.
    fit_runs, held_runs : sequence of PreparedRun
        Runs the coefficients are fitted on, and runs they are only scored on (may be empty).
    noise : NoiseFloor
        Sensor noise per run and signal (the RSS_w weights).
    signals : sequence of str
        The scored signals (those every run has are used).
    speed_factor : dict, optional
        run_id -> cruise speed factor (``EffectModel.match_speeds``).
    max_evaluations : int
        Simulations of the BOBYQA fit per fitted parameter.
    search_span : float
        Search range of each coefficient c: ``c -/+ search_span |c|`` (module docstring).
    height_fraction : float, optional
        Where the force acts, as a fraction of the rider's CoM height above the deck frame
        origin (default the effect's: 1, at the CoM; 0: at the deck's pitch axis).
    fit_height : bool
        Fit the height too (from ``height_fraction``, default 1), within 0-1.5.
    executor : optional
        An open :func:`~scooter_drake.executors.make_executor`: the cruise states and each
        evaluation's runs are simulated there in parallel (the same numbers as here).
    cruise_states : dict, optional
        Cruise states to use and fill (those the ranking made of the same base model and runs:
        keyed by content, :class:`~scooter_drake.evaluation.evaluator.ModelEvaluator`).

    Returns
    -------
    LawLoopResult or None
        None when the law cannot be closed; :func:`law_refusal` gives the reason.
    """
    if law_refusal(law) is not None:
        return None
    fit_runs, held_runs = tuple(fit_runs), tuple(held_runs)
    runs = fit_runs + held_runs
    signals = tuple(s for s in signals if all(s in r.data for r in runs))
    height = (1.0 if height_fraction is None else height_fraction) if fit_height else None
    parameters = _search_parameters(law, search_span, height)
    placed = _with_effect(base_config, height_fraction)  # the fixed height, coefficients 0
    placed_height = float(placed.effects[EFFECT][HEIGHT_PARAMETER])
    record = not any(t.startswith("brake") for t in law.terms)  # lever-gated: the window
    model = EffectModel(placed, (EFFECT,), parameters, fit_runs, noise, signals, record=record)
    base = EffectModel(base_config, (), None, fit_runs, noise, signals, record=record)
    base.speed_factor = dict(speed_factor or {})
    if cruise_states is not None:
        base.evaluator.cruise_states = cruise_states
    base.prepare(runs, executor)
    fit_before = base.score_at(np.zeros(0), None, executor)
    held_before = base.score_at(np.zeros(0), held_runs, executor) if held_runs else None
    model.speed_factor = dict(base.speed_factor)
    # at zero coefficients the effect adds no system: the placed model is the base model, and
    # restarts from the base model's cruise states, which the ranking saved settle_s before
    # the onset on its way (ModelEvaluator.also_lead_s; tests/test_law_loop.py)
    if EFFECT not in (base_config.effects or {}):
        model.evaluator.cruise_base = base_config
    model.share_cruise_states(base).share_cells(base).prepare(runs, executor)
    # the coefficients' deviations are not reported (the law's are): no Hessian
    result = fit_candidate(
        model, held_runs, max_evaluations=max_evaluations, executor=executor, uncertainty=False
    )
    fitted = dict(zip(result.names, result.x, strict=True))
    return LawLoopResult(
        law=law,
        terms=tuple(law.terms),
        start={t: float(law.coef[t]) for t in law.terms},
        coefficients={t: float(fitted[f"{EFFECT}.{TERM_PARAMETERS[t][0]}"]) for t in law.terms},
        units={t: TERM_PARAMETERS[t][1] for t in law.terms},
        augmented=_with_effect(placed, None, result.names, result.x),
        fit_before=fit_before,
        fit_after=result.fit,
        held_before=held_before,
        held_after=result.held_out,
        candidate=result,
        height_fraction=float(fitted.get(f"{EFFECT}.{HEIGHT_PARAMETER}", placed_height)),
    )
