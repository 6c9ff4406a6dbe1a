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
