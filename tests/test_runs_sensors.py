"""Sensor model of the virtual rig: noise, bias, quantisation, resampling, clock offset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from scooter_drake.runs import (
    ChannelNoise,
    RunVariation,
    SensorConfig,
    align_body_to_vehicle,
    apply_sensors,
    draw_run_variation,
    read_run,
    write_run,
)
from scooter_drake.runs.sensors import draw_biases
from scooter_drake.runs.synthetic import example_run

# Long constant truth (600 s at 500 Hz clean -> 120 000 samples at 200 Hz).
TRUTH = {"ax_deck_mps2": -1.2345, "gyro_trunk_y_radps": 0.4321, "omega_rear_radps": 50.0123}


def _constant_clean(seconds: float = 600.0, fs: float = 500.0) -> pd.DataFrame:
    t = np.arange(int(seconds * fs) + 1) / fs
    return pd.DataFrame({"time_s": t, **{k: np.full(len(t), v) for k, v in TRUTH.items()}})


def _expected_sd(model: ChannelNoise) -> float:
    # white noise plus uniform quantisation error (Sheppard): sd^2 + q^2 / 12
    return math.sqrt(model.noise_sd**2 + model.quantisation_step**2 / 12)


@pytest.mark.parametrize("quantise", [True, False])
def test_noise_sd_and_bias_match_configuration(quantise):
    cfg = SensorConfig()
    cfg.tachometer = dataclasses.replace(cfg.tachometer, bias=0.1)  # default has no bias
    if not quantise:
        cfg.accelerometer = dataclasses.replace(cfg.accelerometer, quantisation_step=0.0)
        cfg.gyroscope = dataclasses.replace(cfg.gyroscope, quantisation_step=0.0)
        cfg.tachometer = dataclasses.replace(cfg.tachometer, quantisation_step=0.0)
    out = apply_sensors(_constant_clean(), cfg, np.random.default_rng(7))
    assert len(out) == 120_001
    for name, truth in TRUTH.items():
        model = cfg.channel(name)
        err = out[name].to_numpy() - truth
        assert err.mean() == pytest.approx(model.bias, rel=0.10), name
        assert err.std() == pytest.approx(_expected_sd(model), rel=0.10), name
        if not quantise:
            assert err.std() == pytest.approx(model.noise_sd, rel=0.10), name


def test_quantisation_grid_and_saturation():
    t = np.arange(1000) / 200.0
    clean = pd.DataFrame({"time_s": t, "gyro_shank_x_radps": 40.0, "omega_front_radps": 12.345})
    out = apply_sensors(clean, SensorConfig(), np.random.default_rng(0))
    full_scale = math.radians(2000.0)
    assert np.allclose(out["gyro_shank_x_radps"], full_scale)  # clipped at +/-2000 deg/s
    steps = out["omega_front_radps"].to_numpy() / 0.05
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)  # multiples of 0.05 rad/s
    assert 65536 * SensorConfig().gyroscope.quantisation_step == pytest.approx(2 * full_scale)


def test_same_seed_same_output_different_seed_differs():
    clean = _constant_clean(seconds=5.0)
    a = apply_sensors(clean, SensorConfig(), np.random.default_rng(123))
    b = apply_sensors(clean, SensorConfig(), np.random.default_rng(123))
    c = apply_sensors(clean, SensorConfig(), np.random.default_rng(124))
    pd.testing.assert_frame_equal(a, b)
    assert not a["ax_deck_mps2"].equals(c["ax_deck_mps2"])


def _noise_free() -> SensorConfig:
    zero = ChannelNoise()
    return SensorConfig(accelerometer=zero, gyroscope=zero, tachometer=zero)


def test_resampling_500hz_to_200hz_grid():
    t = np.arange(1001) / 500.0  # 2 s
    clean = pd.DataFrame(
        {"time_s": t, "ax_deck_mps2": 3.0 * t - 1.0, "brake": (t > 1).astype(float)}
    )
    out = apply_sensors(clean, _noise_free(), np.random.default_rng(0))
    np.testing.assert_allclose(np.diff(out["time_s"]), 0.005, rtol=1e-9)
    assert len(out) == 401  # 0 .. 2 s at 200 Hz
    np.testing.assert_allclose(out["ax_deck_mps2"], 3.0 * out["time_s"] - 1.0, atol=1e-12)
    assert set(out["brake"].unique()) <= {0.0, 1.0}


def test_trigger_offset_stamps_body_late_and_alignment_undoes_it():
    t = np.arange(2001) / 1000.0
    f = 2.0
    clean = pd.DataFrame(
        {
            "time_s": t,
            "ax_deck_mps2": np.cos(2 * np.pi * f * t),
            "gyro_trunk_x_radps": np.sin(2 * np.pi * f * t),
        }
    )
    off = 0.0137
    out = apply_sensors(clean, _noise_free(), np.random.default_rng(0), trigger_offset_s=off)
    tm = out["time_s"].to_numpy()
    # body stamp = vehicle time + offset: the value logged at stamp t is the truth at t - off
    clean_bound = (2 * np.pi * f) ** 2 * 0.001**2 / 8  # interpolating the 1 kHz clean signal
    body_truth = np.sin(2 * np.pi * f * (tm - off))
    np.testing.assert_allclose(out["gyro_trunk_x_radps"], body_truth, atol=clean_bound)
    assert tm[0] == pytest.approx(0.015)  # first stamp with t - off >= 0 on the 5 ms grid
    np.testing.assert_allclose(out["ax_deck_mps2"], np.cos(2 * np.pi * f * tm), atol=clean_bound)
    aligned = align_body_to_vehicle(out, off)
    ta = aligned["time_s"].to_numpy()
    bound = (2 * np.pi * f) ** 2 * 0.005**2 / 8 + clean_bound
    assert np.abs(aligned["gyro_trunk_x_radps"] - np.sin(2 * np.pi * f * ta)).max() <= bound


def test_per_run_bias_draw_distribution():
    cfg = SensorConfig(gyroscope=ChannelNoise(bias=0.005, bias_sd=0.004))
    rng = np.random.default_rng(5)
    draws = np.array(
        [draw_biases(cfg, ["gyro_trunk_x_radps"], rng)["gyro_trunk_x_radps"] for _ in range(4000)]
    )
    assert draws.mean() == pytest.approx(0.005, abs=3 * 0.004 / math.sqrt(4000))
    assert draws.std() == pytest.approx(0.004, rel=0.05)
    fixed = draw_biases(SensorConfig(), ["gyro_trunk_x_radps", "ax_deck_mps2"], rng)
    assert fixed == {"gyro_trunk_x_radps": 0.005, "ax_deck_mps2": 0.02}


def test_measured_virtual_run_is_a_valid_run_file(tmp_path):
    df, meta = example_run(n_samples=500, fs_hz=500.0)
    df["brake"] = 0.0
    df["throttle"] = 0.5
    out = apply_sensors(df, SensorConfig(), np.random.default_rng(1), trigger_offset_s=0.004)
    meta = dataclasses.replace(meta, sampling_rate_hz=200.0, trigger_offset_s=0.004)
    run = read_run(write_run(out, meta, tmp_path / "virtual.csv"))
    assert len(run.data) == len(out) and run.absent_signals == ()


def test_run_variation_draws():
    var = RunVariation(
        braking_level_sd=0.05,
        onset_time_sd_s=0.2,
        initial_speed_sd_mps=0.3,
        trigger_offset_mean_s=0.01,
        trigger_offset_sd_s=0.002,
    )
    rng = np.random.default_rng(11)
    draws = [
        draw_run_variation(var, rng, braking_level=0.5, t_brake_s=2.0, initial_speed_mps=6.94)
        for _ in range(5000)
    ]
    level = np.array([d.braking_level for d in draws])
    onset = np.array([d.t_brake_s for d in draws])
    speed = np.array([d.initial_speed_mps for d in draws])
    offset = np.array([d.trigger_offset_s for d in draws])
    assert level.std() == pytest.approx(0.05, rel=0.05) and level.mean() == pytest.approx(
        0.5, abs=0.003
    )
    assert onset.std() == pytest.approx(0.2, rel=0.05) and onset.mean() == pytest.approx(
        2.0, abs=0.01
    )
    assert speed.std() == pytest.approx(0.3, rel=0.05) and speed.mean() == pytest.approx(
        6.94, abs=0.015
    )
    assert offset.std() == pytest.approx(0.002, rel=0.05) and offset.mean() == pytest.approx(
        0.01, abs=1e-4
    )
    again = draw_run_variation(
        var, np.random.default_rng(11), braking_level=0.5, t_brake_s=2.0, initial_speed_mps=6.94
    )
    assert again == draws[0]
    clipped = [
        draw_run_variation(
            RunVariation(braking_level_sd=1.0),
            rng,
            braking_level=1.0,
            t_brake_s=0.0,
            initial_speed_mps=0.0,
        )
        for _ in range(200)
    ]
    assert all(0.0 <= d.braking_level <= 1.0 and d.initial_speed_mps >= 0.0 for d in clipped)
