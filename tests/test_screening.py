"""The screen of single-parameter candidates (``diagnosis.screening``, ``attribution.
screen_or_fit``): the quadratic's minimum by hand, a candidate the data hold no evidence for is
not fitted, and a candidate the screen passes gets the very result of a fit without the screen.

The stand-in models have the interface of :class:`EffectModel`, count their simulations and
have objectives of known shape (a bowl, a rising line), so what the screen should do is known
without the simulator.
"""

import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis import attribution, screening
from scooter_drake.diagnosis.likelihood import ResidualScore
from scooter_drake.parameters import Parameter, ParameterSet

N = 1000  # samples of the stand-in's residual (white: N_eff = N)


class StandIn:
    """A drag-area candidate (search range 0-1.5 m^2, neutral 0 at the lower bound) whose fit
    objective f = J / N is ``shape(x)``; its 'frames' are the point simulated."""

    effect_names = ("aero_drag",)
    record = True
    through_braking = False
    runs = ("fit_run",)

    def __init__(self, shape, rho=lambda x: 0.0):
        drag = Parameter("aero_drag.cda_m2", "effects.aero_drag.cda_m2", 0.0, 1.5, 0.0, "m^2")
        self.parameters = ParameterSet([drag])
        self.shape, self.rho = shape, rho
        self.simulations = []

    def objective_and_frames(self, x, executor=None):
        self.simulations.append(float(x[0]))
        return float(self.shape(x[0])), {"fit_run": float(x[0])}

    def __call__(self, x) -> float:
        return self.objective_and_frames(x)[0]

    def score_frames(self, frames, runs) -> ResidualScore:
        x = frames[runs[0]]
        f, rho = float(self.shape(x)), float(self.rho(x))
        return ResidualScore(rss_w=f * N, n=N, rho=rho, per_signal=pd.DataFrame(), j=f * N)

    def score_at(self, x, runs=None, executor=None):
        self.simulations.append(float(x[0]))
        return self.score_frames({"fit_run": float(x[0])}, ("fit_run",))


def test_the_quadratic_minimum_by_hand():
    # q(x) = (x - 0.6)^2 through 0, 0.375, 0.75: vertex inside [0, 1.5], q = 0 there
    x = [0.0, 0.375, 0.75]
    f = [(v - 0.6) ** 2 for v in x]
    assert screening.predicted_minimum(x, f, 0.0, 1.5) == pytest.approx(0.0, abs=1e-12)
    # q(x) = x: rises from the bound, minimum at the bound (the first point)
    assert screening.predicted_minimum(x, x, 0.0, 1.5) == pytest.approx(0.0, abs=1e-12)
    # q(x) = (x - 2)^2, vertex beyond the upper bound: q(1.5) = 0.25
    f = [(v - 2.0) ** 2 for v in x]
    assert screening.predicted_minimum(x, f, 0.0, 1.5) == pytest.approx(0.25)
    # concave q(x) = -x^2: minimised at the far end of the range, -2.25 (a long extrapolation)
    f = [-(v**2) for v in x]
    assert screening.predicted_minimum(x, f, 0.0, 1.5) == pytest.approx(-2.25)
    # not a quadratic through three distinct finite points: undefined, so fitted
    assert math.isnan(screening.predicted_minimum([0.0, 0.0, 1.0], [1.0, 1.0, 2.0], 0.0, 1.5))
    assert math.isinf(screening.predicted_drop(x, [0.0, math.nan, 1.0], 0.0, 1.5, 0.0, N))


def test_the_threshold_is_half_the_bic_penalty():
    penalty = math.log(N)  # k ln N_eff for one parameter
    assert not screening.worth_fitting(0.49 * penalty, N)
    assert screening.worth_fitting(0.51 * penalty, N)


def test_a_candidate_with_no_evidence_is_not_fitted():
    """f rises from the neutral value (drag adds only error): three simulations, no fit, no
    Hessian; the result stays at the neutral value and says it was screened."""
    model = StandIn(lambda x: 2.0 + 0.1 * x)
    result = attribution.screen_or_fit(model, max_evaluations=40)
    assert result.screened
    assert len(model.simulations) == screening.POINTS
    assert result.x[0] == 0.0
    assert result.fit.objective == pytest.approx(2.0)
    assert result.predicted_drop == pytest.approx(0.0, abs=1e-9)
    assert result.held_out is None  # the caller gives it the base model's


def test_a_candidate_the_screen_passes_is_fitted_as_without_it():
    """A bowl at 0.6 m^2 (a drop of 0.36 N = 360 in -2 ln L): fitted, to the same value, score
    and number of evaluations as fit_candidate alone, and with not one simulation more (the
    fit takes the screen's three points from it)."""

    def bowl(x):
        return 1.0 + (x - 0.6) ** 2

    screened_model, plain_model = StandIn(bowl), StandIn(bowl)
    result = attribution.screen_or_fit(screened_model, max_evaluations=40)
    plain = attribution.fit_candidate(plain_model, max_evaluations=40)
    assert not result.screened
    assert result.predicted_drop == pytest.approx(N * 0.36, rel=1e-9)
    assert result.x[0] == plain.x[0]
    assert result.fit.objective == plain.fit.objective
    assert result.evaluations == plain.evaluations
    assert screened_model.simulations == plain_model.simulations
    assert result.x[0] == pytest.approx(0.6, abs=3e-3)


def test_a_small_but_real_drop_is_fitted():
    """A bowl at 0.05 m^2 whose drop is 6 in -2 ln L, near the BIC penalty ln 1000 = 6.9: the
    quadratic through the wide first points still sees it (the bowl is a quadratic)."""
    depth = 6.0 / N

    def bowl(x):
        return 1.0 + depth * ((x - 0.05) ** 2 / 0.05**2 - 1.0)

    result = attribution.screen_or_fit(StandIn(bowl), max_evaluations=40)
    assert not result.screened
    assert result.predicted_drop == pytest.approx(6.0, rel=1e-6)


def test_an_effect_whose_base_residual_is_a_slow_drift_is_fitted():
    """The base model's residual of a missing grade is a slow drift (lag-1 autocorrelation
    0.99: N_eff = 5 of the base's 1000 samples); the candidate's, at its optimum, is white.
    A drop of f by 0.01 is 10 in -2 ln L over all samples, above half of ln 1000 = 3.5: the
    effect is fitted. (Counted in the base's N_eff it was 0.05, below half of ln 5 = 0.8, and
    the effect was screened out: session 15's failed proof.)"""

    def bowl(x):
        return 1.0 + 0.01 * ((x - 0.6) ** 2 / 0.36 - 1.0)

    model = StandIn(bowl, rho=lambda x: 0.99 if x == 0.0 else 0.0)
    result = attribution.screen_or_fit(model, max_evaluations=40)
    assert not result.screened
    assert result.x[0] == pytest.approx(0.6, abs=3e-3)


def test_multi_parameter_candidates_are_always_fitted():
    class Pair(StandIn):
        effect_names = ("brake_actuation",)

        def __init__(self):
            super().__init__(lambda x: 0.0)
            a = Parameter("brake_actuation.dead_s", "effects.brake_actuation.dead_s", 0, 0.2, 0)
            b = Parameter("brake_actuation.lag_s", "effects.brake_actuation.lag_s", 0, 0.2, 0)
            self.parameters = ParameterSet([a, b])

        def objective_and_frames(self, x, executor=None):
            self.simulations.append(tuple(x))
            f = 2.0 + float(np.sum(x))  # no evidence: a screen would drop it
            return f, {"fit_run": f}

        def score_frames(self, frames, runs):
            f = frames[runs[0]]
            return ResidualScore(rss_w=f * N, n=N, rho=0.0, per_signal=pd.DataFrame(), j=f * N)

        def score_at(self, x, runs=None, executor=None):
            return self.score_frames(self.objective_and_frames(x)[1], ("fit_run",))

    result = attribution.screen_or_fit(Pair(), max_evaluations=10)
    assert not result.screened
    assert math.isnan(result.predicted_drop)


def test_a_screened_candidate_ranks_as_the_base_model_with_its_penalty():
    """In the table a screened candidate has the base model's fit and held-out scores: delta
    BIC = k ln N_eff = ln 1000, a held-out delta of 0, not significant, does not enter."""
    base = ResidualScore(rss_w=2000.0, n=N, rho=0.0, per_signal=pd.DataFrame(), j=2000.0)
    held = ResidualScore(rss_w=3000.0, n=N, rho=0.0, per_signal=pd.DataFrame(), j=3000.0)
    model = StandIn(lambda x: 2.0 + 0.1 * x)
    result = attribution.screen_or_fit(model, max_evaluations=40)
    result.held_out = held
    table = attribution.candidate_table([result], {(True, False): (base, held)})
    row = table.iloc[0]
    assert row["delta BIC"] == pytest.approx(math.log(N))
    assert row["held-out delta"] == 0.0
    assert row["screened"] and not row["significant"] and not row["enters"]
    assert "not fitted: screened" in row["parameters"]


@pytest.mark.parametrize(
    "name",
    [
        "aero_drag",
        "rolling_resistance",
        "road_grade",
        "road_friction",
        "tyre_relaxation",
        "lever_rate",
    ],
)
def test_a_candidate_at_its_neutral_value_is_the_base_model(tiny_files, name):
    """The screen gives a screened candidate the base model's held-out score: a candidate at its
    neutral value adds nothing (zero drag area, grade and rolling resistance, the model's own
    friction, an instant lever), so it must score as the base model on the same samples."""
    from tiny_data import short_lumped

    from scooter_drake.diagnosis.report import _prepare_campaign
    from scooter_drake.runs.io import read_dataset

    raw = read_dataset(tiny_files["dataset"])
    campaign = _prepare_campaign(raw, short_lumped(), ["ax_deck_mps2", "omega_rear_radps"],
                                 None, "metadata", False)  # fmt: skip
    params = attribution.effect_parameters([name])
    model = attribution.EffectModel(short_lumped(), (name,), params, tuple(campaign.fit),
                                    campaign.noise, tuple(campaign.signals))  # fmt: skip
    base = attribution.EffectModel(short_lumped(), (), None, tuple(campaign.fit),
                                   campaign.noise, tuple(campaign.signals))  # fmt: skip
    plain = base.plain_as(*attribution.fit_mode(model))
    model.share_cells(plain.label_cells(campaign.fit))
    neutral = np.array([p.initial for p in params])
    here, there = model.score_at(neutral), plain.score_at(np.zeros(0))
    assert here.j == pytest.approx(there.j, rel=1e-9, abs=1e-9)
    assert here.rss_w == pytest.approx(there.rss_w, rel=1e-9)
