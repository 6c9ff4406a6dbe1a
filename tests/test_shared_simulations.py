"""Simulations a diagnosis makes once and shares: the base model's records (``verdict.
remembered_records``) and the cruise states made on the workers (``ModelEvaluator.prepare``).

Each shared result must be the one made directly: a fixed-step simulation is deterministic, and
its first part does not depend on when it will end (causality), so a record up to the onset is
the first part of the same record through the braking, sample for sample.
"""

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis import verdict


@pytest.fixture(scope="module")
def campaign(tiny_files):
    from tiny_data import short_lumped

    from scooter_drake.diagnosis.report import _prepare_campaign
    from scooter_drake.runs.io import read_dataset

    raw = read_dataset(tiny_files["dataset"])
    c = _prepare_campaign(raw, short_lumped(), ["ax_deck_mps2", "omega_rear_radps"], None,
                          "metadata", False)  # fmt: skip
    return short_lumped(), tuple(c.runs)


@pytest.mark.parametrize("matched", [False, True])
def test_a_record_to_the_onset_is_the_first_part_of_the_whole_record(
    campaign, monkeypatch, matched
):
    """Also with the cruise speed matched (a second run from the first's saved state)."""
    config, runs = campaign
    factor = {run.run_id: 1.02 for run in runs} if matched else None
    direct = verdict.simulate_records(config, runs, factor, None, until_onset=True)
    original = verdict._record_frame
    with verdict.remembered_records():
        verdict.simulate_records(config, runs, factor, None, until_onset=False)
        counted = []  # records simulated from here on
        monkeypatch.setattr(verdict, "_record_frame", lambda j: counted.append(j) or original(j))
        cut = verdict.simulate_records(config, runs, factor, None, until_onset=True)
        again = verdict.simulate_records(config, runs, factor, None, until_onset=False)
    assert not counted  # neither simulated again
    for run in runs:
        pd.testing.assert_frame_equal(cut[run.run_id].reset_index(drop=True),
                                      direct[run.run_id].reset_index(drop=True),
                                      check_exact=True)  # fmt: skip
        assert again[run.run_id][verdict.TIME].iloc[-1] > cut[run.run_id][verdict.TIME].iloc[-1]


def test_a_record_is_known_by_the_model_it_simulates(campaign, monkeypatch):
    """A config logged at another rate is simulated as the same record (record_config logs
    every plant step): the diagnosis' evidence and its candidate scores ask for it that way."""
    import copy

    config, runs = campaign
    original = verdict._record_frame
    with verdict.remembered_records():
        verdict.simulate_records(config, runs[:1], None, None, until_onset=False)
        counted = []
        monkeypatch.setattr(verdict, "_record_frame", lambda j: counted.append(j) or original(j))
        fine = copy.deepcopy(config)
        fine.numerics.log_period_s = fine.numerics.time_step_s
        verdict.simulate_records(fine, runs[:1], None, None, until_onset=True)
        assert not counted
        other = copy.deepcopy(config)
        other.maneuver.throttle_level = 0.9  # another model: simulated
        verdict.simulate_records(other, runs[:1], None, None, until_onset=True)
        assert len(counted) == 1


def test_a_remembered_record_is_a_copy(campaign):
    config, runs = campaign
    with verdict.remembered_records():
        first = verdict.simulate_records(config, runs[:1], None, None, until_onset=True)
        first[runs[0].run_id]["ax_deck_mps2"] = np.nan  # a caller changes its frame
        second = verdict.simulate_records(config, runs[:1], None, None, until_onset=True)
    assert np.isfinite(second[runs[0].run_id]["ax_deck_mps2"]).all()
    assert verdict._MEMO is None  # nothing kept outside the context


def test_cruise_states_made_on_workers_equal_those_made_here(campaign):
    from scooter_drake.diagnosis.attribution import EffectModel, NoiseFloor
    from scooter_drake.executors import make_executor

    config, runs = campaign
    signals = ("ax_deck_mps2", "omega_rear_radps")
    noise = NoiseFloor.from_runs(runs, signals)
    here = EffectModel(config, (), None, runs, noise, signals).prepare(runs)
    with make_executor(workers=2) as executor:
        there = EffectModel(config, (), None, runs, noise, signals).prepare(runs, executor)
    a, b = here.evaluator.cruise_states, there.evaluator.cruise_states
    assert a.keys() == b.keys() and len(a) >= 1
    for key in a:
        assert a[key].time_s == b[key].time_s
        for x, y in zip(a[key].discrete_state, b[key].discrete_state, strict=True):
            np.testing.assert_array_equal(x, y)


def test_the_records_of_a_fit_are_those_of_its_evidence_check(campaign, monkeypatch):
    """The records a candidate's fit made at its fitted x (road friction: the whole record
    through the braking, each run's cruise speed rematched; fitting and held-out runs), kept
    for its evidence check, are those the check asks for: none simulated again, the frames
    those of a simulation."""
    import types

    from scooter_drake.diagnosis.attribution import (
        EffectModel,
        NoiseFloor,
        _remember,
        effect_parameters,
    )
    from scooter_drake.diagnosis.evidence import with_values

    config, runs = campaign
    signals = ("ax_deck_mps2", "omega_rear_radps")
    model = EffectModel(config, ("road_friction",), effect_parameters(["road_friction"]),
                        runs[:1], NoiseFloor.from_runs(runs, signals), signals)  # fmt: skip
    assert model.record and model.through_braking
    model.speed_factor = {run.run_id: 1.02 - 0.01 * i for i, run in enumerate(runs)}
    x = np.array([0.8])
    made = {**model.simulate(x), **model.simulate(x, runs[1:])}  # as fit_candidate makes them
    result = types.SimpleNamespace(x=x, names=model.parameters.names, records=made)
    checked = with_values(config, result)  # the model the evidence check simulates
    direct = verdict.simulate_records(checked, runs, model.speed_factor, None)
    original = verdict._record_frame
    with verdict.remembered_records():
        _remember((model, runs[1:]), result)
        counted = []
        monkeypatch.setattr(verdict, "_record_frame", lambda j: counted.append(j) or original(j))
        kept = verdict.simulate_records(checked, runs, model.speed_factor, None)
    assert not counted and result.records is None
    for run in runs:
        pd.testing.assert_frame_equal(kept[run.run_id], direct[run.run_id], check_exact=True)


@pytest.mark.parametrize("rider", ["lumped", "anatomical"])
def test_cruise_states_saved_on_the_way_are_those_of_runs_to_each_lead(campaign, rider):
    """One simulation from rest, stopped at the earlier lead on its way, gives each lead the
    state of a run from rest to it, bit for bit (the diagram is discrete: where it stops
    changes nothing)."""
    import copy

    from scooter_drake.simulate import cruise_state, cruise_states

    config = copy.deepcopy(campaign[0])
    config.model.rider = rider
    both = cruise_states(config, (0.55, 3.0))
    assert list(both) == [3.0, 0.55]
    for lead, state in both.items():
        direct = cruise_state(config, lead_s=lead)
        assert state.time_s == direct.time_s == config.maneuver.t_brake_s - lead
        np.testing.assert_array_equal(state.plant_state, direct.plant_state)
        assert len(state.discrete_state) == len(direct.discrete_state)
        for x, y in zip(state.discrete_state, direct.discrete_state, strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.fixture(scope="module")
def drag_window(campaign):
    """A candidate that acts before the onset, fitted on the window with the cruise speeds
    matched: each run is simulated, then simulated again with its cut-off rematched."""
    from scooter_drake.diagnosis.attribution import EffectModel, NoiseFloor, effect_parameters

    config, runs = campaign
    signals = ("ax_deck_mps2", "omega_rear_radps")
    noise = NoiseFloor.from_runs(runs, signals)
    model = EffectModel(config, ("aero_drag",), effect_parameters(["aero_drag"]), runs,
                        noise, signals, record=False)  # fmt: skip
    model.speed_factor = {run.run_id: 1.0 + 0.01 * i for i, run in enumerate(runs)}
    return model.prepare(runs)


def test_windows_simulated_on_workers_equal_those_simulated_here(drag_window):
    from scooter_drake.executors import make_executor

    model = drag_window
    assert len(model.runs) >= 2 and not model.record and not model.after_onset
    x = np.array([0.9])
    here = model.simulate(x)
    with make_executor(workers=2) as executor:
        there = model.simulate(x, None, executor)
        cost_there = model.objective_and_frames(x, executor)[0]
    assert list(there) == list(here)
    for key in here:
        pd.testing.assert_frame_equal(there[key], here[key], check_exact=True)
    assert cost_there == model(x)


def test_the_run_that_measures_the_speed_ends_at_the_onset(drag_window):
    """The rematched window is the one rematched on a first run through the whole window
    (the speed is measured before the onset, and a run's first part does not depend on when
    it ends), and the first run ends at the onset."""
    model = drag_window
    x, runs = np.array([0.9]), model.runs
    full = model.evaluator.simulate(x, model.cases(runs))  # the first run as before
    expected = model.evaluator.simulate(x, model._rematched(full, runs))
    got = model.simulate(x)
    assert model.rematches and list(got) == list(expected)
    for key in expected:
        pd.testing.assert_frame_equal(got[key], expected[key], check_exact=True)
    cut = model.evaluator.simulate(x, model.cases(runs), window_s=0.0)
    step = model.base.numerics.time_step_s
    for key, frame in cut.items():
        assert frame["time_s"].iloc[-1] <= model.base.maneuver.t_brake_s + step
        assert full[key]["time_s"].iloc[-1] >= model.base.maneuver.t_brake_s + 2.0


def test_a_ranked_fit_gets_its_deviations_when_taken_and_they_are_its_own(drag_window, monkeypatch):
    """A fit of a ranking (with its base scores) computes no Hessian; the deviations added
    when the forward selection takes it are those of the fit with its Hessian (a simulation
    is deterministic), and the table states them."""
    from scooter_drake.diagnosis import attribution, identifiability

    here = attribution.fit_candidate(drag_window, max_evaluations=4)
    calls, hessian = [], identifiability.hessian
    monkeypatch.setattr(identifiability, "hessian", lambda *a: calls.append(1) or hessian(*a))
    ranked = attribution._fit_one((drag_window, (), 4, (here.fit, None)))
    assert not calls and ranked.no_deviations and np.isnan(ranked.uncertainty).all()
    assert ranked.covariance is None and ranked.records is None  # a window: no records
    np.testing.assert_array_equal(ranked.x, here.x)
    assert "no deviation" in attribution.table_row(ranked, here.fit, None)["parameters"]
    attribution.add_deviations(ranked, drag_window)
    assert calls and not ranked.no_deviations
    np.testing.assert_array_equal(ranked.uncertainty, here.uncertainty)
    assert np.isfinite(ranked.uncertainty).all()
    assert "+/-" in attribution.table_row(ranked, here.fit, None)["parameters"]


def test_a_whole_record_fit_returns_its_records_when_it_enters(campaign):
    """Road friction, fitted on the whole record through the braking: against a base model
    scored at the far end of its range it enters, and its records at x (fitting and held-out
    runs) come back for its evidence check; against its own fitted score (delta BIC
    k ln N_eff > 0) it cannot enter, and they do not."""
    from scooter_drake.diagnosis import attribution

    config, runs = campaign
    signals = ("ax_deck_mps2", "omega_rear_radps")
    model = attribution.EffectModel(config, ("road_friction",),
                                    attribution.effect_parameters(["road_friction"]), runs[:1],
                                    attribution.NoiseFloor.from_runs(runs, signals),
                                    signals)  # fmt: skip
    far = model.score_at(np.array([model.parameters[0].lower]))
    held = model.score_at(np.array([model.parameters[0].lower]), runs[1:])
    taken = attribution._fit_one((model, runs[1:], 2, (far, held)))
    assert attribution.enters(taken, (far, held)) and set(taken.records) == {
        run.run_id for run in runs
    }
    refused = attribution._fit_one((model, runs[1:], 2, (taken.fit, taken.held_out)))
    assert not attribution.enters(refused, (taken.fit, taken.held_out))
    assert refused.records is None


def test_a_fit_on_workers_is_the_fit_here_and_its_hessian_can_be_left_out(drag_window):
    from scooter_drake.diagnosis.attribution import fit_candidate
    from scooter_drake.executors import make_executor

    here = fit_candidate(drag_window, max_evaluations=4)
    with make_executor(workers=2) as executor:
        there = fit_candidate(drag_window, max_evaluations=4, executor=executor,
                              uncertainty=False)  # fmt: skip
    np.testing.assert_array_equal(there.x, here.x)
    assert there.fit.objective == here.fit.objective
    assert there.evaluations == here.evaluations
    assert np.isfinite(here.uncertainty).all() and np.isnan(there.uncertainty).all()
    assert there.covariance is None


@pytest.mark.parametrize(
    "effect, values",
    [
        ("gyro_bias", {"trunk_y_radps": 0.01, "thigh_z_radps": -0.02, "shank_z_radps": 0.03}),
        ("time_offset", {"offset_s": 0.013}),
        ("imu_misalignment", {"pitch_rad": 0.05}),
    ],
)
def test_a_measurement_only_effect_is_the_base_window_measured(campaign, effect, values):
    """Its window is the base model's, simulated once, as its sensors report it: the same
    frames as a simulation with the effect in the diagram (the anatomical rider, whose gyro
    and body columns the effects change)."""
    import copy

    from scooter_drake.diagnosis.attribution import EffectModel, NoiseFloor, effect_parameters
    from scooter_drake.effects import registry

    config, runs = campaign
    config = copy.deepcopy(config)
    config.model.rider = "anatomical"
    signals = ("ax_deck_mps2", "omega_rear_radps")
    parameters = effect_parameters([effect])
    model = EffectModel(config, (effect,), parameters, runs, NoiseFloor.from_runs(runs, signals),
                        signals)  # fmt: skip
    assert registry()[effect].measurement_only() and model.measured_only
    x = np.array([values[name.split(".", 1)[1]] for name in parameters.names])
    fast = model.simulate(x)
    assert set(model.plain_frames) == {run.run_id for run in runs}
    full = model.evaluator.simulate(x, model.cases(runs))  # the effect in the diagram
    for key, frame in full.items():
        changed = [c for c in frame if not frame[c].equals(model.plain_frames[key][c])]
        assert changed, f"{effect} changed no column of {key}: the test could not fail"
        pd.testing.assert_frame_equal(fast[key], frame, check_exact=True)
        assert fast[key].attrs == frame.attrs
    again = model.simulate(x)  # from the kept windows: nothing simulated
    pd.testing.assert_frame_equal(again[runs[0].run_id], fast[runs[0].run_id], check_exact=True)


def test_effects_that_change_the_dynamics_are_simulated():
    from scooter_drake.effects import registry

    dynamic = {"aero_drag", "brake_actuation", "lever_rate", "neuromuscular_delay",
               "road_friction", "road_grade", "rolling_resistance", "tyre_relaxation",
               "lumbar_compliance", "residual_force"}  # fmt: skip
    known = registry()
    assert dynamic <= set(known)
    assert not any(known[name].measurement_only() for name in dynamic)
    assert {n for n in known if known[n].measurement_only()} == {
        "gyro_bias",
        "time_offset",
        "imu_misalignment",
    }


def test_a_record_with_a_sensor_effect_is_the_plain_record_measured(campaign, monkeypatch):
    """Whole records of a model with a misaligned IMU (after a drag, which changes the dynamics):
    the records of the model without it, remembered, measured with it; the same frames as the
    records simulated with it in the diagram."""
    import copy

    from scooter_drake.diagnosis.verdict import split_sensors

    config, runs = campaign
    config = copy.deepcopy(config)
    config.effects = {"aero_drag": {"cda_m2": 0.5}, "imu_misalignment": {"pitch_rad": 0.04}}
    dynamic, sensors = split_sensors(config)
    assert list(dynamic.effects) == ["aero_drag"] and [e.name for e, _ in sensors] == [
        "imu_misalignment"
    ]
    factor = {run.run_id: 1.01 for run in runs}
    jobs = [(config, run, factor[run.run_id], False) for run in runs]
    direct = {job[1].run_id: verdict._record_frame(job) for job in jobs}  # in the diagram
    original = verdict._record_frame
    with verdict.remembered_records():
        plain = verdict.simulate_records(dynamic, runs, factor, None)
        counted = []
        monkeypatch.setattr(verdict, "_record_frame", lambda j: counted.append(j) or original(j))
        measured = verdict.simulate_records(config, runs, factor, None)
    assert not counted  # the remembered plain records
    for run in runs:
        key = run.run_id
        assert not measured[key]["ax_deck_mps2"].equals(plain[key]["ax_deck_mps2"])
        pd.testing.assert_frame_equal(measured[key], direct[key], check_exact=True)


def test_sensors_measured_before_a_grade_are_simulated_in_the_diagram():
    """A grade corrects the accelerometer too; an IMU misalignment before it in the config is
    applied first there, so the record is not split (the order would change the reading)."""
    from scooter_drake.config import SimulationConfig
    from scooter_drake.diagnosis.verdict import split_sensors

    config = SimulationConfig()
    config.effects = {"imu_misalignment": {"pitch_rad": 0.04}, "road_grade": {"grade_rad": 0.02}}
    assert split_sensors(config) == (config, [])
    config.effects = {"road_grade": {"grade_rad": 0.02}, "imu_misalignment": {"pitch_rad": 0.04}}
    dynamic, sensors = split_sensors(config)
    assert list(dynamic.effects) == ["road_grade"] and len(sensors) == 1
