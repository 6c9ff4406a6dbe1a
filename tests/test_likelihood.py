"""The diagnosis' likelihood on synthetic residuals (no simulation): the discrepancy per cell
profiled out (Box & Draper), the accelerometer offset as a
per-run nuisance.

Every expected value is a hand calculation from injected values: white noise of sd sigma, an
offset of k sigma in one cell gives a mean square of (1 + k^2) sigma^2 there.
"""

import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis.effect_model import NoiseFloor
from scooter_drake.diagnosis.likelihood import block_slopes, score
from scooter_drake.evaluation.prepared import PreparedRun

DT = 0.005
T_B = 5.0
SIGMA = 0.1
N_SEED = 3


def _run(signal, offset_in_braking=0.0, bias=0.0, seed=N_SEED):
    """A measured run: white noise of sd SIGMA, plus ``bias`` everywhere and
    ``offset_in_braking`` from 1 s to 2 s after the onset."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 10.0, DT)
    y = rng.normal(0.0, SIGMA, len(t)) + bias
    y[(t >= T_B + 1.0) & (t < T_B + 2.0)] += offset_in_braking
    return PreparedRun("r1", 1.0, T_B, pd.DataFrame({"time_s": t, signal: y}))


def _frame(signal):
    t = np.arange(0.0, 10.0, DT)
    return {"r1": pd.DataFrame({"time_s": t, signal: np.zeros(len(t))})}


def _cells():
    """Cells of the record: standstill before 2 s, cruise to the onset, braking after."""
    t = np.arange(0.0, 10.0, DT) - T_B
    labels = np.select([t < -3.0, t < 0.0], ["standstill", "cruise"], "braking").astype(object)
    return {"r1": (t, labels, np.full(len(t), 5.0))}


def _score(run, signal, cells=None):
    noise = NoiseFloor({("r1", signal): SIGMA})
    return score(_frame(signal), [run], noise, None, [signal], math.inf, math.inf, cells)


def test_one_cell_is_the_log_of_its_mean_square():
    run = _run("gyro_trunk_y_radps", offset_in_braking=3 * SIGMA)
    s = _score(run, "gyro_trunk_y_radps")
    z = run.data.gyro_trunk_y_radps.to_numpy() / SIGMA
    assert s.j == pytest.approx(len(z) * math.log(np.mean(z**2)))
    # one second of 9 sigma^2 in ten: mean square 1.9 sigma^2 (within the noise's scatter)
    assert s.j / len(z) == pytest.approx(math.log(1.9), abs=0.05)


def test_cells_at_the_noise_count_nothing_the_offset_cell_counts_its_own_log():
    run = _run("gyro_trunk_y_radps", offset_in_braking=3 * SIGMA)
    s = _score(run, "gyro_trunk_y_radps", _cells())
    # braking: 5 s, of which 1 s at +3 sigma: mean square (1 + 9/5) sigma^2 over 1000 samples;
    # standstill and cruise at the noise (mean square ~1, truncated to 0 or a little above)
    assert s.j == pytest.approx(1000 * math.log(1 + 9 / 5), rel=0.05)


def test_accelerometer_offset_is_a_nuisance_the_gyro_offset_is_not():
    """A 2 sigma bias on the whole record: the accelerometer's is profiled out (its standstill
    mean), the gyroscope's stays (the library's gyro_bias effect is its model)."""
    ax = _score(_run("ax_deck_mps2", bias=2 * SIGMA), "ax_deck_mps2", _cells())
    gyro = _score(_run("gyro_trunk_y_radps", bias=2 * SIGMA), "gyro_trunk_y_radps", _cells())
    assert ax.j < 0.01 * 2000  # every cell back at the noise
    assert gyro.j == pytest.approx(2000 * math.log(1 + 4), rel=0.05)


def test_block_slope_of_a_ramp_and_of_white_noise():
    """A ramp a i (i the sample) has the block slope a over n = 0.2 s / 5 ms = 40 samples, in
    units of the slope's noise sd 1 / sqrt(sum (i - mean)^2) = 1 / sqrt(40 (40^2 - 1) / 12):
    a sqrt(5330); white noise of unit sd gives unit-variance slopes."""
    t = np.arange(200) * DT
    cruise = np.full(200, "cruise", dtype=object)
    slopes, labels = block_slopes(0.5 * np.arange(200.0), cruise, t)
    assert len(slopes) == 5 and set(labels) == {"cruise"}
    assert slopes == pytest.approx(0.5 * math.sqrt(40 * (40**2 - 1) / 12))
    noise = np.random.default_rng(1).standard_normal(40_000)
    white, _ = block_slopes(noise, np.full(40_000, "cruise", dtype=object), np.arange(40_000) * DT)
    assert len(white) == 1000 and np.var(white) == pytest.approx(1.0, abs=0.15)  # 3 sd of var


def test_block_slopes_keep_standstill_and_stay_within_a_phase():
    labels = np.array(["standstill"] * 30 + ["acceleration"] * 50 + ["cruise"] * 80, dtype=object)
    z = np.arange(160.0)
    slopes, out = block_slopes(z, labels, np.arange(160) * DT)
    # 30 standstill levels as they are; one block of 40 in the 50 acceleration samples; two
    # in the 80 cruise samples (no block spans the acceleration-cruise boundary)
    assert list(out) == ["standstill"] * 30 + ["acceleration"] + ["cruise"] * 2
    assert slopes[:30] == pytest.approx(z[:30])


def test_wheel_speed_offset_counts_as_a_level_not_as_a_slope():
    """A 3 sigma offset of a wheel speed over the cruise: as levels its cell's J is
    n ln(1 + 9); by slopes the offset has no slope and the cell is at the noise."""
    run = _run("omega_rear_radps")
    t = run.data.time_s.to_numpy()
    run.data.loc[(t >= 2.0) & (t < T_B), "omega_rear_radps"] += 3 * SIGMA
    noise = NoiseFloor({("r1", "omega_rear_radps"): SIGMA})
    args = (_frame("omega_rear_radps"), [run], noise, None, ["omega_rear_radps"], math.inf, 0.0)
    levels = score(*args, _cells())
    slopes = score(*args, _cells(), slopes=True)
    assert levels.j == pytest.approx(600 * math.log(10.0), rel=0.05)  # 3 s of cruise
    assert slopes.j < 0.02 * levels.j
