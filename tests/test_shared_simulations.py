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
