"""Do the sensors agree on a chosen effect's size (diagnosis/consistency.py)? The decision rule
on hand-made fits, and which sensor groups are refitted; no simulation."""

from types import SimpleNamespace

import numpy as np

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.consistency import check, disagreements, disagrees, group_models
from scooter_drake.diagnosis.effect_model import NoiseFloor

NAMES = ["brake_actuation.dead_time_s", "brake_actuation.time_constant_s"]


def fit(x, sd, name="brake_actuation", record=False):
    return SimpleNamespace(name=name, names=NAMES, units=["s", "s"], x=np.array(x),
                           uncertainty=np.array(sd), record=record)  # fmt: skip


def test_a_sensor_disagrees_when_its_own_data_reject_the_all_signal_values():
    # session 13 (delta BIC of the group's own fit, its -2 ln L at the all-signal values less
    # at its own): lumbar truth, wheel speeds alone (-67.2, +33.4): they reject 9.7 + 98 ms.
    # Controlled rig, deck accelerometer alone (-14.3, -44.1): its own fit is worse than the
    # all-signal values, no rejection. Scatter, wheels alone (-3.1, 0.0): not significant
    assert disagrees(-67.2, 33.4) and disagrees(-16.4, 22.0)
    assert not disagrees(-14.3, -44.1) and not disagrees(-3.1, -0.0006)
    assert not disagrees(-5.0, 50.0)  # rejects, but knows too little on its own


def test_the_note_names_the_parameters_apart_by_more_than_ten_percent():
    joint = fit([0.0097, 0.0983], [0.0044, 0.0063])
    (note,) = disagreements(joint, fit([0.0488, 0.0778], [0.0016, 0.0026]), "wheel speeds", 33.4)
    assert note.startswith("brake_actuation: the data of the wheel speeds alone reject")
    assert "(by 33 in -2 ln L)" in note
    assert "dead_time_s 0.0097 from all signals, 0.0488 s from the wheel speeds" in note
    assert "time_constant_s 0.0983 from all signals, 0.0778 s" in note  # 21 % apart
    # 40.0 and 41.0 ms, 80 and 79 ms: within 10 %, whatever the likelihood says: no note
    same = fit([0.0400, 0.0800], [0.0001, 0.0001])
    assert disagreements(same, fit([0.0410, 0.0790], [0.0001, 0.0001]), "wheels", 50.0) == []


def test_only_a_single_effect_fitted_on_the_braking_window_is_checked():
    for joint in (None, fit([0.01, 0.1], [0.01, 0.01], name="aero_drag+brake_actuation"),
                  fit([0.01, 0.1], [0.01, 0.01], record=True)):  # fmt: skip
        assert check(SimulationConfig(), joint, (), None, (), None, None, 40) == (None, [])


def test_each_sensor_group_of_the_diagnosed_signals_is_refitted_alone():
    noise = NoiseFloor({})
    lumped = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps")
    groups = group_models(SimulationConfig(), "brake_actuation", (), noise, lumped, None)
    assert [(g, m.signals) for g, m, _ in groups] == [
        ("wheel speeds", ("omega_front_radps", "omega_rear_radps")),
        ("deck accelerometer", ("ax_deck_mps2",)),
    ]
    body = (*lumped, "gyro_trunk_y_radps")
    assert [
        g for g, _, _ in group_models(SimulationConfig(), "brake_actuation", (), noise, body, None)
    ] == [  # fmt: skip
        "wheel speeds",
        "deck accelerometer",
        "body gyroscopes",
    ]
    wheels = ("omega_front_radps", "omega_rear_radps")  # one group: nothing to compare
    assert group_models(SimulationConfig(), "brake_actuation", (), noise, wheels, None) == []
