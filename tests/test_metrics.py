"""Tests of the braking metrics on synthetic runs with hand-computed values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from scooter_drake.evaluation.metrics import (
    BrakingRequirement,
    MetricSettings,
    braking_metrics,
    braking_metrics_frame,
    check_requirement,
    mfdd,
    peak_deceleration,
    stopping_point,
    wheel_lock,
)

DT = 0.001
WHEEL_RADIUS = 0.125


def piecewise_run(
    v0: float, phases: list[tuple[float, float]], t_b: float = 1.0, t_end: float = 6.0
) -> pd.DataFrame:
    """Cruise at ``v0`` until ``t_b``, then constant decelerations.

    ``phases`` is a list of ``(deceleration [m/s^2], speed at the end of the phase [m/s])``;
    the last phase ends at standstill. Speed, position and accelerometer are exact samples of
    the analytic motion.
    """
    t = np.arange(int(round(t_end / DT)) + 1) * DT
    v = np.full_like(t, v0)
    x = v0 * t
    ax = np.zeros_like(t)
    t_start, v_start, x_start = t_b, v0, v0 * t_b
    for a, v_stop in phases:
        dur = (v_start - v_stop) / a
        sel = (t >= t_start) & (t < t_start + dur)
        tau = t[sel] - t_start
        v[sel] = v_start - a * tau
        x[sel] = x_start + v_start * tau - 0.5 * a * tau**2
        ax[sel] = -a
        later = t >= t_start + dur
        x_start = x_start + (v_start**2 - v_stop**2) / (2 * a)
        t_start, v_start = t_start + dur, v_stop
        v[later] = v_stop
        x[later] = x_start + v_stop * (t[later] - t_start)
        ax[later] = 0.0
    omega = v / WHEEL_RADIUS
    return pd.DataFrame(
        {
            "time_s": t,
            "speed_mps": v,
            "x_deck_m": x,
            "ax_deck_mps2": ax,
            "omega_front_radps": omega,
            "omega_rear_radps": omega.copy(),
        }
    )


# --------------------------------------------------------------------------------------------
# constant deceleration: v0 = 6 m/s, a = 4 m/s^2 from t_b = 1 s


@pytest.fixture
def constant_run() -> pd.DataFrame:
    return piecewise_run(6.0, [(4.0, 0.0)])


def test_constant_deceleration_with_zero_stop_threshold(constant_run):
    # stop at exactly v = 0: time v0 / a = 1.5 s, distance v0^2 / (2 a) = 4.5 m
    t_stop, s_stop = stopping_point(constant_run, 1.0, stop_speed_mps=0.0)
    assert t_stop == pytest.approx(1.5, abs=1e-9)
    assert s_stop == pytest.approx(4.5, abs=1e-6)


def test_constant_deceleration_metrics(constant_run):
    m = braking_metrics(constant_run, 1.0)
    # stop threshold 0.05 m/s: time (6 - 0.05) / 4, distance (36 - 0.05^2) / 8
    assert m["initial_speed_mps"] == pytest.approx(6.0)
    assert m["stopped"] is True
    assert m["stopping_time_s"] == pytest.approx(5.95 / 4.0, abs=1e-9)
    assert m["stopping_distance_m"] == pytest.approx((36.0 - 0.0025) / 8.0, abs=1e-6)
    assert m["mfdd_mps2"] == pytest.approx(4.0, rel=1e-6)
    assert m["peak_decel_mps2"] == pytest.approx(4.0)
    assert m["mean_decel_mps2"] == pytest.approx(6.0 / (5.95 / 4.0))
    assert m["passes_min_decel"] is True
    assert m["min_decel_threshold_mps2"] == 3.5
    # the wheels roll (omega = v / r), so they never count as locked
    assert np.isnan(m["rear_lock_onset_s"]) and m["rear_lock_duration_s"] == 0.0
    assert np.isnan(m["front_lock_onset_s"]) and m["front_lock_total_s"] == 0.0


def test_distance_by_trapezoid_when_position_absent(constant_run):
    m = braking_metrics(constant_run.drop(columns="x_deck_m"), 1.0)
    assert m["stopping_distance_m"] == pytest.approx((36.0 - 0.0025) / 8.0, abs=1e-6)
    assert m["mfdd_mps2"] == pytest.approx(4.0, rel=1e-6)


def test_t_b_between_samples(constant_run):
    # braking starts at 1.0 s; measuring from t_b = 0.9995 s adds a 0.5 ms cruise at 6 m/s
    m = braking_metrics(constant_run, 0.9995)
    assert m["stopping_time_s"] == pytest.approx(5.95 / 4.0 + 0.0005, abs=1e-9)
    assert m["stopping_distance_m"] == pytest.approx((36.0 - 0.0025) / 8.0 + 0.003, abs=1e-6)


# --------------------------------------------------------------------------------------------
# piecewise deceleration: MFDD differs from mean deceleration


def test_piecewise_mfdd_differs_from_mean():
    """v0 = 10 m/s; 2 m/s^2 down to 6 m/s (2 s), then 6 m/s^2 to standstill (1 s).

    v_b = 8 m/s, v_e = 1 m/s. s_b = (100 - 64) / (2*2) = 9 m. s_e = (100 - 36) / 4 + (36 - 1) /
    12 = 16 + 35/12 m. MFDD = (64 - 1) / (2 (7 + 35/12)) = 63 / (119/6) = 378/119 = 3.176 m/s^2,
    whereas v0 / t_stop = 10/3 and v0^2 / (2 s_stop) = 100 / 38.
    """
    run = piecewise_run(10.0, [(2.0, 6.0), (6.0, 0.0)])
    d_m = mfdd(run, 1.0)
    assert d_m == pytest.approx(378.0 / 119.0, rel=1e-5)
    # the regulation's km/h form: (28.8^2 - 3.6^2) / (25.92 * 119/12)
    assert d_m == pytest.approx((28.8**2 - 3.6**2) / (25.92 * 119.0 / 12.0), rel=1e-5)
    m = braking_metrics(run, 1.0, settings=MetricSettings(stop_speed_mps=0.0))
    assert m["stopping_time_s"] == pytest.approx(3.0, abs=1e-9)
    assert m["stopping_distance_m"] == pytest.approx(19.0, abs=1e-5)
    assert m["mean_decel_mps2"] == pytest.approx(10.0 / 3.0)
    assert abs(m["mfdd_mps2"] - m["mean_decel_mps2"]) > 0.1
    assert m["peak_decel_mps2"] == pytest.approx(6.0)
    assert m["passes_min_decel"] is False  # 3.18 < 3.5
    # a rear-brake-only run is held to 0.44 * 3.5 = 1.54 m/s^2
    assert braking_metrics(run, 1.0, "rear")["passes_min_decel"] is True


def test_mfdd_ignores_reaction_phase():
    """A 0.5 s coast at v0 after t_b lies above 0.8 v0, so MFDD is still the deceleration."""
    run = piecewise_run(6.0, [(4.0, 0.0)], t_b=1.5)
    assert mfdd(run, 1.0) == pytest.approx(4.0, rel=1e-6)
    t_stop, _ = stopping_point(run, 1.0, 0.0)
    assert t_stop == pytest.approx(2.0, abs=1e-9)


# --------------------------------------------------------------------------------------------
# wheel lock


def test_rear_lock_interval_onset_duration_total(constant_run):
    run = constant_run.copy()
    rear = run["omega_rear_radps"].to_numpy().copy()
    # locked between 1.2 s and 1.6 s (samples 1200..1599) and 1.8 s .. 1.9 s (1800..1899);
    # speeds there are 5.2 .. 3.6 m/s and 2.8 .. 2.4 m/s, above 0.5 m/s
    rear[1200:1600] = 0.1
    rear[1800:1900] = -0.2
    run["omega_rear_radps"] = rear
    onset, duration, total = wheel_lock(run, 1.0, "rear")
    assert onset == pytest.approx(0.2, abs=1e-9)
    assert duration == pytest.approx(0.4, abs=1e-9)
    assert total == pytest.approx(0.5, abs=1e-9)
    m = braking_metrics(run, 1.0)
    assert m["rear_lock_onset_s"] == pytest.approx(0.2, abs=1e-9)
    assert m["rear_lock_duration_s"] == pytest.approx(0.4, abs=1e-9)
    assert np.isnan(m["front_lock_onset_s"])


def test_slow_wheel_at_low_speed_is_not_a_lock(constant_run):
    # near standstill omega = v / r < 0.3 rad/s only when v < 0.0375 m/s < 0.5 m/s: no lock
    onset, duration, total = wheel_lock(constant_run, 1.0, "front")
    assert np.isnan(onset) and duration == 0.0 and total == 0.0


def test_lock_until_end_of_record():
    t = np.arange(0.0, 1.0, 0.01)
    df = pd.DataFrame(
        {"time_s": t, "speed_mps": np.full_like(t, 3.0), "omega_rear_radps": np.zeros_like(t)}
    )
    onset, duration, total = wheel_lock(df, 0.5, "rear")
    assert onset == pytest.approx(0.0)
    assert duration == pytest.approx(0.99 - 0.5)
    assert total == pytest.approx(0.49)
    with pytest.raises(ValueError, match="front"):
        wheel_lock(df, 0.5, "middle")
    with pytest.raises(ValueError, match="omega_front_radps"):
        wheel_lock(df, 0.5, "front")


# --------------------------------------------------------------------------------------------
# rider metrics and optional columns


def test_rider_metrics(constant_run):
    run = constant_run.copy()
    t = run["time_s"].to_numpy()
    n = t.size
    gyro = np.zeros(n)
    gyro[500] = 2.0  # before t_b: ignored
    gyro[1300] = -1.3
    gyro[1400] = 0.9
    com = np.full(n, 0.10)
    com[1000:] = 0.10 + 0.15 * np.sin(np.pi * (t[1000:] - 1.0) / 2.0) ** 2  # max 0.25 at 2 s
    hand = np.full(n, 40.0)
    hand[1700] = 310.0
    foot = np.full(n, 0.02)  # 2 cm offset before braking
    foot[1000:] = 0.02 - 0.03 * np.clip(t[1000:] - 1.0, 0.0, 1.0)  # slides to -0.01 m
    run["gyro_trunk_y_radps"] = gyro
    run["rider_com_x_rel_deck_m"] = com
    run["hand_force_N"] = hand
    run["foot_slip_m"] = foot
    m = braking_metrics(run, 1.0)
    assert m["peak_trunk_pitch_rate_radps"] == pytest.approx(1.3)
    assert m["rider_com_forward_m"] == pytest.approx(0.15)
    assert m["peak_hand_force_N"] == pytest.approx(310.0)
    assert m["foot_slip_m"] == pytest.approx(0.03)


def test_optional_metrics_absent_are_nan():
    t = np.arange(0.0, 3.0, 0.01)
    v = np.clip(5.0 - 5.0 * np.clip(t - 1.0, 0.0, None), 0.0, None)  # 5 m/s^2 from 1 s
    m = braking_metrics(pd.DataFrame({"time_s": t, "speed_mps": v}), 1.0)
    for key in (
        "peak_decel_mps2",
        "rear_lock_onset_s",
        "rear_lock_duration_s",
        "front_lock_onset_s",
        "peak_trunk_pitch_rate_radps",
        "rider_com_forward_m",
        "peak_hand_force_N",
        "foot_slip_m",
    ):
        assert np.isnan(m[key]), key
    assert m["mfdd_mps2"] == pytest.approx(5.0, rel=1e-6)
    assert m["stopping_time_s"] == pytest.approx(4.95 / 5.0, abs=1e-9)


def test_required_columns_and_t_b_checked():
    t = np.arange(0.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="'speed_mps'"):
        braking_metrics(pd.DataFrame({"time_s": t}), 0.2)
    with pytest.raises(ValueError, match="'time_s'"):
        braking_metrics(pd.DataFrame({"speed_mps": t}), 0.2)
    with pytest.raises(ValueError, match="outside"):
        braking_metrics(pd.DataFrame({"time_s": t, "speed_mps": t}), 5.0)
    with pytest.raises(ValueError, match="brakes"):
        braking_metrics(pd.DataFrame({"time_s": t, "speed_mps": 1.0 - t}), 0.2, "left")


def test_run_that_does_not_stop():
    t = np.arange(0.0, 2.0, 0.01)
    v = 5.0 - 1.0 * np.clip(t - 1.0, 0.0, None)  # ends at 4.01 m/s > 0.1 v0
    m = braking_metrics(pd.DataFrame({"time_s": t, "speed_mps": v}), 1.0)
    assert m["stopped"] is False
    assert np.isnan(m["stopping_time_s"]) and np.isnan(m["stopping_distance_m"])
    assert np.isnan(m["mfdd_mps2"])
    assert m["passes_min_decel"] is False


# --------------------------------------------------------------------------------------------
# peak deceleration options


def test_peak_deceleration_window_and_filter(constant_run):
    run = constant_run.copy()
    ax = run["ax_deck_mps2"].to_numpy().copy()
    ax[1200] = -20.0  # 1-sample spike during braking
    ax[2600] = -30.0  # jolt after the stop (t_stop = 2.4875 s): excluded by braking_metrics
    run["ax_deck_mps2"] = ax
    assert braking_metrics(run, 1.0)["peak_decel_mps2"] == pytest.approx(20.0)
    assert peak_deceleration(run, 1.0) == pytest.approx(30.0)  # whole record after t_b
    # a 10 Hz zero-phase low-pass spreads the 1 ms spike (area 0.016 m/s) over ~0.1 s: the
    # peak is close to the 4 m/s^2 plateau
    filtered = braking_metrics(run, 1.0, settings=MetricSettings(decel_filter_hz=10.0))
    assert abs(filtered["peak_decel_mps2"] - 4.0) < 0.5
    with pytest.raises(ValueError, match="Nyquist"):
        peak_deceleration(run, 1.0, filter_hz=600.0)


# --------------------------------------------------------------------------------------------
# requirement


def test_braking_requirement_thresholds():
    req = BrakingRequirement()
    assert req.threshold("both") == 3.5
    assert req.threshold("front") == pytest.approx(1.54)
    assert req.threshold("rear") == pytest.approx(1.54)
    with pytest.raises(ValueError, match="brakes"):
        req.threshold("hand")
    assert check_requirement(3.5, "both").passes is True
    assert check_requirement(3.49, "both").passes is False
    assert check_requirement(1.6, "rear").passes is True
    assert check_requirement(1.5, "front").passes is False
    assert check_requirement(float("nan"), "both").passes is False
    custom = BrakingRequirement(min_decel_mps2=5.0, single_brake_fraction=0.5)
    res = check_requirement(2.6, "front", custom)
    assert (res.threshold_mps2, res.passes) == (2.5, True)
    with pytest.raises(ValueError, match="single_brake_fraction"):
        BrakingRequirement(single_brake_fraction=1.5)
    with pytest.raises(ValueError, match="min_decel_mps2"):
        BrakingRequirement(min_decel_mps2=-1.0)


def test_metrics_frame_one_row(constant_run):
    df = braking_metrics_frame(constant_run, 1.0, "front", run="heavy_1")
    assert df.shape[0] == 1
    assert df.loc[0, "run"] == "heavy_1"
    assert df.loc[0, "brakes"] == "front"
    assert df.loc[0, "min_decel_threshold_mps2"] == pytest.approx(1.54)
    assert df.loc[0, "stopping_time_s"] == pytest.approx(5.95 / 4.0, abs=1e-9)
    assert df.loc[0, "setting_stop_speed_mps"] == 0.05
