"""A law of the residual turned into a force of the model and fitted in closed loop.

The rig's truth has a force no library effect describes, defined here (never in the library):
a retarding force -c S_b v on the deck while the lever is pulled (a foot dragged on the rear
fender as the rider brakes, c = 5 N s/m), or a viscous force -c v in every moving phase
(c = 3 N s/m). The pooled force law of the base model's residual, on the measured speed
(:mod:`scooter_drake.diagnosis.laws`), must name the form and size; the law turned into
``residual_force`` and fitted in the closed-loop simulator
(:mod:`scooter_drake.diagnosis.law_loop`) must remove most of the residual, on the fitting
(heavy) run and on the held-out (medium, light) runs. Lumped rider, short maneuver, sensor
biases and run-to-run variation off (as tests/test_diagnosis.py).
"""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from pydrake.multibody.tree import BodyIndex
from truth_rigs import controlled_rig, lever_drag, short, viscous

from scooter_drake.diagnosis.attribution import DEFAULT_SIGNALS, NoiseFloor
from scooter_drake.diagnosis.law_loop import close_law_loop, law_refusal
from scooter_drake.diagnosis.laws import best_subset_residual_law
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.effects import default_candidates, registry
from scooter_drake.effects.residual_force import (
    HEIGHT_PARAMETER,
    TERM_PARAMETERS,
    ResidualForceSystem,
    residual_force_N,
)
from scooter_drake.evaluation.prepared import prepare_run
from scooter_drake.evaluation.validation import simulate_levels
from scooter_drake.runs import read_dataset
from scooter_drake.simulate import simulate

# injected coefficient [N s/m] and rig hook of each truth-only force (tests/truth_rigs.py)
TRUTHS = {"lever_drag": (5.0, lever_drag), "viscous": (3.0, viscous)}


@dataclasses.dataclass
class Campaign:
    fit: list  # the heavy run
    held: list  # medium and light
    laws: dict  # speed ("measured", "simulated") -> the pooled force law
    noise: NoiseFloor
    signals: list


_campaigns = {}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    def get(name):
        if name not in _campaigns:
            _, hook = TRUTHS[name]
            folder = tmp_path_factory.mktemp(name)
            controlled_rig(short(), folder, extra_systems=(hook,))
            _campaigns[name] = _prepare(read_dataset(folder))
        return _campaigns[name]

    return get


def _prepare(raw) -> Campaign:
    """The runs as the diagnosis prepares them (measured onsets), the base model's force laws."""
    signals = [s for s in DEFAULT_SIGNALS if all(s in r.data for r in raw)]
    runs = [prepare_run(r, signals, body_cutoff_hz=None, onset_from_metadata=True) for r in raw]
    model = short()
    plant = MakeScooterDiagram(model).plant
    mass_kg = plant.CalcTotalMass(plant.CreateDefaultContext())
    frames = simulate_levels(model, [r.braking_level for r in runs], after_s=2.0)
    laws = {
        speed: best_subset_residual_law(
            runs, frames, model.maneuver.t_brake_s, scale=mass_kg, unit="N", speed=speed
        )
        for speed in ("measured", "simulated")
    }
    fit = [r for r in runs if r.braking_level == 1.0]
    held = [r for r in runs if r.braking_level != 1.0]
    return Campaign(fit, held, laws, NoiseFloor.from_runs(runs, signals), signals)


@pytest.mark.parametrize(("name", "terms"), [("lever_drag", ("brake*v",)), ("viscous", ("v",))])
def test_the_force_law_names_the_truth_only_force(campaign, name, terms):
    """On the measured speed the law has the injected form and size (within 30 %); on the
    simulated speed, which drifts from the measured one late in the stop, it does not."""
    c, _ = TRUTHS[name]
    law = campaign(name).laws["measured"]
    assert law.significant and law.terms == terms, law.describe()
    assert -law.coef[terms[0]] == pytest.approx(c, rel=0.30), law.describe()
    assert law.speed == "measured" and "measured wheel speed" in law.window
    assert campaign(name).laws["simulated"].terms != terms  # what the equation error fixes


@pytest.mark.parametrize(
    "name",  # the viscous law acts before the onset: closed on whole records (slow)
    ["lever_drag", pytest.param("viscous", marks=pytest.mark.slow)],
)
def test_the_law_fitted_in_closed_loop_removes_most_of_the_residual(campaign, name):
    c = campaign(name)
    law = c.laws["measured"]
    result = close_law_loop(law, short(), c.fit, c.held, c.noise, c.signals)
    assert result is not None and result.terms == law.terms, law_refusal(law)
    assert result.fit_drop_percent >= 50.0, result.describe()
    assert result.held_drop_percent >= 50.0, result.describe()
    (term,) = law.terms
    assert result.coefficients[term] < 0.0  # retarding, as the law
    values = result.augmented.effects["residual_force"]
    assert values[TERM_PARAMETERS[term][0]] == result.coefficients[term]
    assert result.fit_after.rss_w < result.fit_before.rss_w


def test_the_closed_loop_finds_where_the_force_acts(campaign):
    """The truth's force acts at the deck's pitch axis: fitted with the height free, the force
    goes there and its coefficient is the injected one (the lock's load shift at the CoM
    height otherwise takes part of it)."""
    c = campaign("lever_drag")
    result = close_law_loop(c.laws["measured"], short(), c.fit, c.held, c.noise, c.signals,
                            fit_height=True)  # fmt: skip
    assert result.height_fraction < 0.2, result.describe()
    assert -result.coefficients["brake*v"] == pytest.approx(5.0, rel=0.10), result.describe()
    assert min(result.fit_drop_percent, result.held_drop_percent) >= 95.0, result.describe()


class _Stop(Exception):
    """Raised in place of the fit: what is tested happens before it."""


def test_the_loop_takes_the_base_cruise_states_it_is_given(campaign, monkeypatch):
    """The base model's cruise states that the ranking made of the same runs (keyed by their
    content), at its lead and on the way ``settle_s`` before the onset, where the law model
    restarts, are not simulated again; without them, both are made."""
    from scooter_drake.diagnosis import law_loop
    from scooter_drake.diagnosis.attribution import EffectModel
    from scooter_drake.evaluation import evaluator

    c = campaign("lever_drag")
    runs = tuple(c.fit) + tuple(c.held)
    ranking = EffectModel(short(), (), None, tuple(c.fit), c.noise, tuple(c.signals))
    ranking.prepare(runs)
    made, leads, original = len(ranking.evaluator.cruise_states), [], evaluator.cruise_states

    def counted(config, leads_s, **kwargs):
        leads.extend(leads_s)
        return original(config, leads_s, **kwargs)

    def stop(*args, **kwargs):
        raise _Stop

    monkeypatch.setattr(evaluator, "cruise_states", counted)
    monkeypatch.setattr(law_loop, "fit_candidate", stop)
    law, (base_lead, settle) = c.laws["measured"], ranking.evaluator._leads()
    assert base_lead < settle  # one cruise per cruise speed (the runs' levels share it)
    assert {lead for _, lead in ranking.evaluator.cruise_states} == {base_lead, settle}
    with pytest.raises(_Stop):
        close_law_loop(law, short(), c.fit, c.held, c.noise, c.signals,
                       cruise_states=ranking.evaluator.cruise_states)  # fmt: skip
    assert not leads and len(ranking.evaluator.cruise_states) == made
    with pytest.raises(_Stop):
        close_law_loop(law, short(), c.fit, c.held, c.noise, c.signals)
    assert leads.count(base_lead) == leads.count(settle) == made / 2 >= 1


def test_a_law_outside_the_vocabulary_is_refused(campaign):
    law = campaign("lever_drag").laws["measured"]
    tyre = dataclasses.replace(law, terms=("slip_rear*Fz_rear",), coef={"slip_rear*Fz_rear": 1.0})
    c = campaign("lever_drag")
    assert close_law_loop(tyre, short(), c.fit, c.held, c.noise, c.signals) is None
    reason = law_refusal(tyre)
    assert "slip_rear*Fz_rear" in reason and "outside the vocabulary" in reason
    weak = dataclasses.replace(law, delta_bic=-1.0)
    assert "not significant" in law_refusal(weak)
    assert "not a force" in law_refusal(dataclasses.replace(law, unit="rad/s"))


# -- the effect ----------------------------------------------------------------------------------

COEFFICIENTS = {
    "c_1_N": -3.0,
    "c_v_Nspm": -1.5,
    "c_v2_Ns2pm2": -0.2,
    "c_brake_N": -20.0,
    "c_brake_v_Nspm": -4.0,
    "c_brake_v2_Ns2pm2": 0.3,
}


def test_residual_force_is_registered_and_not_offered_by_default():
    cls = registry()["residual_force"]
    assert cls.acts_before_onset and not cls.offered_by_default
    assert "residual_force" not in default_candidates()
    names = {p.name for p in cls.parameters}
    assert names == {p for p, _, _ in TERM_PARAMETERS.values()} | {HEIGHT_PARAMETER}
    for p in cls.parameters:
        assert p.plausible_range == (p.lower, p.upper) and p.is_plausible(p.neutral)


def test_residual_force_equals_the_hand_sum():
    v, brake = 6.0, 0.6
    hand = -3.0 - 1.5 * v - 0.2 * v**2 - 20.0 * brake - 4.0 * brake * v + 0.3 * brake * v**2
    assert residual_force_N(COEFFICIENTS, v, brake) == pytest.approx(hand, rel=1e-12)
    system = ResidualForceSystem(values=COEFFICIENTS, height_m=0.7, deck_body_index=BodyIndex(7),
                                 state_size=10, vx_index=6)  # fmt: skip
    context = system.CreateDefaultContext()
    state = np.zeros(10)
    state[6] = v
    system.get_input_port(0).FixValue(context, state)
    system.get_input_port(1).FixValue(context, [0.0, brake])
    (force,) = system.get_output_port().Eval(context)
    np.testing.assert_allclose(force.F_Bq_W.translational(), [hand, 0.0, 0.0], rtol=1e-12)
    np.testing.assert_allclose(force.F_Bq_W.rotational(), 0.0)
    np.testing.assert_allclose(force.p_BoBq_B, [0.0, 0.0, 0.7])
    assert int(force.body_index) == 7


def test_residual_force_in_the_diagram_reads_the_deck_speed_and_the_lever():
    config = short()
    config.maneuver.braking_level = 0.5
    config.effects = {"residual_force": {**COEFFICIENTS, HEIGHT_PARAMETER: 0.5}}
    built = MakeScooterDiagram(config)
    context = built.diagram.CreateDefaultContext()
    context.SetTime(config.maneuver.t_brake_s + 0.5)  # the lever at its level
    plant_context = built.plant.GetMyMutableContextFromRoot(context)
    x = built.plant.GetPositionsAndVelocities(plant_context)
    x[built.indices.velocity(built.indices.deck_x)] = 5.0
    built.plant.SetPositionsAndVelocities(plant_context, x)
    system = built.systems["residual_force"]
    (force,) = system.get_output_port().Eval(system.GetMyContextFromRoot(context))
    hand = residual_force_N(COEFFICIENTS, 5.0, 0.5)
    assert force.F_Bq_W.translational()[0] == pytest.approx(hand, rel=1e-12)
    com = config.model.lumped_rider_com_in_deck_m[2]
    assert force.p_BoBq_B[2] == pytest.approx(0.5 * com)
    assert force.body_index == built.layout.deck_body_index


def test_neutral_residual_force_is_the_base_model():
    """All coefficients zero (any height): no system, the very same frames."""
    config = short()
    config.maneuver.acceleration_s = 3.0
    config.maneuver.braking_s = 1.0
    neutral = dataclasses.replace(config, effects={"residual_force": {HEIGHT_PARAMETER: 0.3}})
    count = len(MakeScooterDiagram(config).diagram.GetSystems())
    assert len(MakeScooterDiagram(neutral).diagram.GetSystems()) == count
    pd.testing.assert_frame_equal(simulate(neutral), simulate(config), check_exact=True)
