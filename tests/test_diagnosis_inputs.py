"""What the diagnosis reports the paper's error on, and its refusal of data it cannot judge
(diagnosis/report.py), before any simulation: a diagnosis on the wheel speeds alone once ran
its whole forward selection and then failed at the error before and after."""

from types import SimpleNamespace

import pandas as pd
import pytest

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.report import _paper_signals

AX, GYRO = "ax_deck_mps2", "gyro_trunk_y_radps"
WHEELS = ["omega_front_radps", "omega_rear_radps"]


def runs(*columns):
    frame = pd.DataFrame({c: [0.0] for c in ("time_s", *columns)})
    return [SimpleNamespace(data=frame), SimpleNamespace(data=frame)]


def anatomical():
    config = SimulationConfig()
    config.model.rider = "anatomical"
    return config


def test_the_paper_error_is_on_the_diagnosed_signals_when_it_can_be():
    assert _paper_signals(runs(AX, GYRO, *WHEELS), [AX, *WHEELS], SimulationConfig()) == [AX]


def test_a_diagnosis_on_the_wheels_alone_reports_the_paper_error_on_what_the_model_simulates():
    data = runs(AX, GYRO, *WHEELS)
    assert _paper_signals(data, WHEELS, SimulationConfig()) == [AX]  # no body gyro: lumped
    assert _paper_signals(data, WHEELS, anatomical()) == [AX, GYRO]


def test_data_without_any_signal_of_the_paper_error_is_refused_up_front():
    with pytest.raises(ValueError, match="none of the paper's Eq. 4-9 signals"):
        _paper_signals(runs(*WHEELS), WHEELS, SimulationConfig())


def test_signals_the_model_does_not_simulate_are_left_out_and_said_so(tiny_files):
    """Body gyros in the data, the lumped rider diagnosed: before session 13 they were fitted
    on silently (no simulated column, no residual) and the error before and after failed after
    the whole selection ("simulated DataFrame has no column 'gyro_trunk_y_radps'")."""
    import dataclasses

    from tiny_data import short_lumped

    from scooter_drake.diagnosis.report import _left_out, _prepare_campaign
    from scooter_drake.runs.io import read_dataset

    raw = [
        dataclasses.replace(r, data=r.data.assign(**{GYRO: 0.0}))
        for r in read_dataset(tiny_files["dataset"])
    ]
    model = short_lumped()
    campaign = _prepare_campaign(raw, model, [AX, GYRO], None, "metadata", False)
    assert campaign.signals == [AX] and campaign.paper_signals == [AX]
    assert campaign.unsimulated == [GYRO]
    assert f"({GYRO}) are not diagnosed" in _left_out(campaign, model)
    with pytest.raises(ValueError, match=f"none of the signals \\['{GYRO}'\\] .* lumped"):
        _prepare_campaign(raw, model, [GYRO], None, "metadata", False)
