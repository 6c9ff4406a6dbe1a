"""Which signals a candidate's fit is scored on (``EffectModel.scored_signals``), on synthetic
frames (no simulation).

A record cut at the onset is scored without the wheel speeds when the deck accelerometer is
there: a wheel speed integrates every earlier force error, so a launch unlike the model's (under
another tyre law) reads as a resistance for the rest of the acceleration. Here the simulated
front wheel runs 50 sigma off the measured one before the onset (a launch lag) and every other
signal is the measurement's noise: the cut record's -2 ln L is then that of the accelerometer
alone, while a fit through the braking, or one without the accelerometer, counts the wheel.
"""

import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.effect_model import EffectModel, NoiseFloor
from scooter_drake.diagnosis.likelihood import score
from scooter_drake.evaluation.prepared import PreparedRun

DT, T_B, SIGMA = 0.005, 5.0, 0.1
SIGNALS = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps")


def measured_and_simulated():
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 8.0, DT)
    data = pd.DataFrame({"time_s": t, **{s: rng.normal(0.0, SIGMA, len(t)) for s in SIGNALS}})
    data["omega_front_radps"] += 20.0  # the wheels turn (no lock cell)
    data["omega_rear_radps"] += 20.0
    frame = pd.DataFrame({"time_s": t, "ax_deck_mps2": 0.0, "omega_front_radps": 20.0,
                          "omega_rear_radps": 20.0})  # fmt: skip
    frame.loc[(t > 2.0) & (t < T_B), "omega_front_radps"] += 50 * SIGMA  # the launch lag
    return PreparedRun("r1", 1.0, T_B, data), {"r1": frame}


def model(effect: str, signals=SIGNALS) -> EffectModel:
    """``effect``'s candidate, its cells given (so nothing is simulated to label them)."""
    run, _ = measured_and_simulated()
    noise = NoiseFloor({("r1", s): SIGMA for s in signals})
    out = EffectModel(SimulationConfig(), (effect,), None, (run,), noise, tuple(signals))
    t = run.data.time_s.to_numpy() - T_B
    labels = np.select([t < -3.0, t < 0.0], ["standstill", "cruise"], "braking").astype(object)
    out.cells = {"r1": (t, labels, np.full(len(t), 5.0))}
    return out


def alone(signals, post_s):
    """-2 ln L of the cut record (or through the braking) on ``signals`` only."""
    run, frames = measured_and_simulated()
    noise = NoiseFloor({("r1", s): SIGMA for s in SIGNALS})
    cells = model("aero_drag").cells
    return score(frames, [run], noise, None, signals, math.inf, post_s, cells).j


def test_a_record_cut_at_the_onset_is_scored_without_the_wheel_speeds():
    drag = model("aero_drag")  # acts before the onset: the record cut at the onset
    assert drag.record and not drag.through_braking
    run, frames = measured_and_simulated()
    j = drag.score_frames(frames, [run]).j
    assert j == pytest.approx(alone(["ax_deck_mps2"], 0.0))
    # the wheel's 50-sigma lag, had it counted: the cruise cell's mean square about 2500
    assert alone(list(SIGNALS), 0.0) - j > 1e3
    # the base model a cut-record candidate is compared with is scored on the same signals
    plain = drag.plain_as(record=True, through_braking=False)
    assert plain.scored_signals == drag.scored_signals == ("ax_deck_mps2",)


def test_a_fit_through_the_braking_or_without_the_accelerometer_keeps_the_wheel_speeds():
    run, frames = measured_and_simulated()
    friction = model("road_friction")  # changes the launch and the braking: through the braking
    assert friction.record and friction.through_braking
    assert friction.scored_signals == SIGNALS
    assert friction.score_frames(frames, [run]).j == pytest.approx(alone(list(SIGNALS), 2.0))
    wheels = model("aero_drag", signals=SIGNALS[1:])  # no accelerometer: the wheels are all
    assert wheels.scored_signals == SIGNALS[1:]
    assert wheels.score_frames(frames, [run]).j > 1e3
    brake = model("brake_actuation")  # the braking window: every signal
    assert not brake.record and brake.scored_signals == SIGNALS
