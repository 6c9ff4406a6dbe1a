"""``attribution.fit_candidate``: the fit's score at its optimum is that of the frames simulated
there during the search (not simulated once more), and the fit stops at its resolution.

A stand-in model with the interface of :class:`EffectModel` counts its simulations; its
objective is a bowl of known minimum, so the fitted value is checked against it.
"""

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis import attribution
from scooter_drake.diagnosis.likelihood import ResidualScore
from scooter_drake.parameters import Parameter, ParameterSet

MINIMUM = 0.6  # the bowl's minimum [m^2], inside the search range 0-1.5


class BowlModel:
    """f(x) = (x - 0.6)^2 + 1e-7 sin(1e5 x): a drag-area fit whose objective is rough far below
    any resolution that matters; its 'frames' are the point they were simulated at."""

    effect_names = ("aero_drag",)
    record = True
    through_braking = False
    runs = ("fit_run",)

    def __init__(self):
        drag = Parameter("cda_m2", "effects.aero_drag.cda_m2", 0.0, 1.5, 0.0, "m^2")
        self.parameters = ParameterSet([drag])
        self.simulations = []

    def _f(self, x) -> float:
        return float((x[0] - MINIMUM) ** 2 + 1e-7 * np.sin(1e5 * x[0]))

    def objective_and_frames(self, x, executor=None):
        self.simulations.append(np.array(x, dtype=float))
        return self._f(x), {"fit_run": np.array(x, dtype=float)}

    def __call__(self, x) -> float:
        return self.objective_and_frames(x)[0]

    def score_frames(self, frames, runs) -> ResidualScore:
        x = frames[runs[0]]
        f = self._f(x)
        return ResidualScore(
            rss_w=f * 1000.0, n=1000, rho=0.0, per_signal=pd.DataFrame(), j=f * 1000.0
        )

    def score_at(self, x, runs=None, executor=None):
        self.simulations.append(np.array(x, dtype=float))
        return self.score_frames({"fit_run": np.array(x, dtype=float)}, ("fit_run",))


def test_the_optimum_is_scored_from_the_frames_the_search_simulated():
    model = BowlModel()
    result = attribution.fit_candidate(model, max_evaluations=40)
    searched = result.evaluations
    hessian = 2  # three points along one axis, the centre known
    assert len(model.simulations) == searched + hessian  # no extra simulation at the optimum
    assert result.fit.objective == pytest.approx(model._f(result.x), abs=0.0)
    assert result.x[0] == pytest.approx(MINIMUM, abs=2e-3 * 1.5)  # within 2 resolutions


def test_the_fit_stops_at_its_resolution(monkeypatch):
    """The 2 k + 1 = 3 last points of the search lie within FIT_RESOLUTION of the range from the
    optimum: BOBYQA stopped there, in fewer evaluations than without the resolution and at the
    same minimum within two resolutions."""
    model = BowlModel()
    result = attribution.fit_candidate(model, max_evaluations=40)
    last = np.array(model.simulations[: result.evaluations][-3:])[:, 0]
    assert np.all(np.abs(last - result.x[0]) <= attribution.FIT_RESOLUTION * 1.5)
    monkeypatch.setattr(attribution, "FIT_RESOLUTION", None)
    unresolved = attribution.fit_candidate(BowlModel(), max_evaluations=40)
    assert result.evaluations < unresolved.evaluations
    assert result.x[0] == pytest.approx(unresolved.x[0], abs=2e-3 * 1.5)


def test_the_fits_go_out_longest_first():
    """Whole-record fits through the braking (road friction, tyre relaxation: the slowest), then
    the other whole-record fits (drag, grade, rolling resistance), then the braking-window fits,
    more parameters first: the longest-processing-time order for the workers."""
    from scooter_drake.config import SimulationConfig

    names = ["brake_actuation", "aero_drag", "lever_rate", "road_friction", "gyro_bias",
             "road_grade", "tyre_relaxation", "rolling_resistance"]  # fmt: skip
    models = [
        attribution.EffectModel(
            SimulationConfig(), (n,), attribution.effect_parameters([n]), (), None
        )
        for n in names
    ]
    ordered = [m.effect_names[0] for m in sorted(models, key=attribution.fit_cost_class,
                                                 reverse=True)]  # fmt: skip
    assert set(ordered[:2]) == {"road_friction", "tyre_relaxation"}
    assert set(ordered[2:5]) == {"aero_drag", "road_grade", "rolling_resistance"}
    assert ordered[5:] == ["gyro_bias", "brake_actuation", "lever_rate"]  # 3, 2, 1 parameters


def test_the_base_records_scored_on_workers_equal_those_scored_here(tiny_files):
    """The base model's whole records (the fitting runs, up to the onset) simulated in two
    worker processes score exactly as in this process: the workers run the same deterministic
    simulation, so sharing them out changes no number."""
    from tiny_data import short_lumped

    from scooter_drake.diagnosis.report import _prepare_campaign
    from scooter_drake.executors import make_executor
    from scooter_drake.runs.io import read_dataset

    raw = read_dataset(tiny_files["dataset"])
    campaign = _prepare_campaign(raw, short_lumped(), ["ax_deck_mps2", "omega_rear_radps"],
                                 None, "metadata", False)  # fmt: skip
    base = attribution.EffectModel(short_lumped(), (), None, tuple(campaign.fit),
                                   campaign.noise, tuple(campaign.signals))  # fmt: skip
    record = base.plain_as(True)  # the record up to the onset
    here = attribution.plain_scores(record, ())[0]
    with make_executor(workers=2) as executor:
        there = attribution.plain_scores(base.plain_as(True), (), executor)[0]
    assert (there.j, there.rss_w, there.rho, there.n) == (here.j, here.rss_w, here.rho, here.n)
