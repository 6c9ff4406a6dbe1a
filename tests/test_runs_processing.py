"""Zero-phase low-pass, braking-onset detection, stop trimming and body/vehicle alignment."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from scooter_drake.runs import (
    ChannelNoise,
    SensorConfig,
    align_body_to_vehicle,
    apply_sensors,
    detect_braking_onset,
    lowpass,
    trim_stop,
)
from scooter_drake.runs.synthetic import (
    LEVEL_DECELERATION_MPS2,
    BrakingProfile,
    synthetic_braking_run,
)

FS = 200.0


def _sine_df(freq_hz: float, seconds: float = 10.0, phase: float = 0.0) -> pd.DataFrame:
    t = np.arange(int(seconds * FS)) / FS
    return pd.DataFrame({"time_s": t, "ax_deck_mps2": np.sin(2 * np.pi * freq_hz * t + phase)})


def _fit(t: np.ndarray, x: np.ndarray, freq_hz: float) -> tuple[float, float]:
    """Least-squares amplitude and phase of a sine of known frequency."""
    w = 2 * np.pi * freq_hz
    a, b = np.linalg.lstsq(np.column_stack([np.sin(w * t), np.cos(w * t)]), x, rcond=None)[0]
    return float(np.hypot(a, b)), float(np.arctan2(b, a))


def _butter_gain_filtfilt(f: float, fc: float = 20.0, order: int = 4) -> float:
    """|H|^2 of a digital (bilinear) Butterworth: the amplitude gain of filtfilt."""
    r = np.tan(np.pi * f / FS) / np.tan(np.pi * fc / FS)
    return 1.0 / (1.0 + r ** (2 * order))


def _steady(df: pd.DataFrame, col: str = "ax_deck_mps2"):
    mid = slice(len(df) // 4, 3 * len(df) // 4)  # away from the filter edges
    return df["time_s"].to_numpy()[mid], df[col].to_numpy()[mid]


def test_lowpass_passband_2hz_within_1_percent():
    amp, _ = _fit(*_steady(lowpass(_sine_df(2.0), ["ax_deck_mps2"])), 2.0)
    assert amp == pytest.approx(1.0, rel=0.01)


def test_lowpass_gain_at_cutoff_is_one_half():
    # filtfilt squares |H|; a Butterworth has |H(fc)|^2 = 1/2 exactly -> amplitude 0.5.
    amp, _ = _fit(*_steady(lowpass(_sine_df(20.0), ["ax_deck_mps2"])), 20.0)
    assert amp == pytest.approx(0.5, abs=0.005)


@pytest.mark.parametrize("freq", [10.0, 30.0, 45.0])
def test_lowpass_gain_matches_butterworth_formula(freq):
    amp, _ = _fit(*_steady(lowpass(_sine_df(freq), ["ax_deck_mps2"])), freq)
    assert amp == pytest.approx(_butter_gain_filtfilt(freq), rel=0.01, abs=1e-6)


def test_lowpass_attenuates_60hz_by_more_than_40db():
    amp, _ = _fit(*_steady(lowpass(_sine_df(60.0), ["ax_deck_mps2"])), 60.0)
    assert 20 * np.log10(amp) < -40.0


def test_lowpass_is_zero_phase():
    df = _sine_df(5.0, phase=0.3)
    out = lowpass(df, ["ax_deck_mps2"])
    t, x = _steady(out)
    _, phase = _fit(t, x, 5.0)
    # sin(wt + 0.3) = sin*cos(0.3) + cos*sin(0.3): arctan2(b, a) = 0.3.
    assert phase == pytest.approx(0.3, abs=1e-3)
    _, raw = _steady(df)
    assert np.argmax(x[:40]) == np.argmax(raw[:40])  # the peak does not move


def test_lowpass_returns_new_frame_and_keeps_input():
    df = _sine_df(60.0)
    df["brake"] = 0.0
    before = df.copy()
    out = lowpass(df)
    pd.testing.assert_frame_equal(df, before)
    assert out is not df
    assert np.abs(out["ax_deck_mps2"].to_numpy()[500:-500]).max() < 0.01
    np.testing.assert_array_equal(out["brake"], df["brake"])  # commands untouched


def test_lowpass_rejects_cutoff_above_nyquist():
    with pytest.raises(ValueError, match="cutoff"):
        lowpass(_sine_df(2.0), ["ax_deck_mps2"], cutoff_hz=120.0)


def _measured_run(level: str, seed: int, *, motor_cut: bool = True, with_brake: bool = False):
    """Realistic 200 Hz run: ax noise sd 0.05 m/s^2, 25 km/h, known off-grid onset."""
    rng = np.random.default_rng(seed)
    dec = LEVEL_DECELERATION_MPS2[level]
    profile = BrakingProfile(
        t_brake_s=1.0 + rng.uniform(0.0, 1.0),
        deceleration_mps2=dec,
        ramp_s=rng.uniform(0.02, 0.05),
        brake_delay_s=rng.uniform(0.0, 0.005),
        motor_cut_mps2=rng.uniform(0.15, 0.35) if motor_cut else 0.0,
        spike_mps2=rng.uniform(0.0, 0.5 * dec),
        initial_speed_mps=6.94,
    )
    clean = synthetic_braking_run(profile, fs_hz=1000.0, rng=rng, with_brake=with_brake)
    config = SensorConfig(accelerometer=ChannelNoise(noise_sd=0.05))
    return apply_sensors(clean, config, rng), profile.t_brake_s


@pytest.mark.parametrize("level", ["light", "medium", "heavy"])
def test_onset_from_ax_within_10ms(level):
    errors = []
    for seed in range(15):
        df, t_true = _measured_run(level, seed)
        errors.append(detect_braking_onset(df) - t_true)
    err_ms = 1e3 * np.array(errors)
    worst = np.abs(err_ms).max()
    print(f"{level}: onset error {err_ms.mean():+.2f} +/- {err_ms.std():.2f} ms, max {worst:.2f}")
    assert np.abs(err_ms).max() <= 10.0
    assert abs(err_ms.mean()) < 3.0  # no systematic lag


@pytest.mark.parametrize("level", ["light", "heavy"])
def test_onset_without_motor_cut_still_within_15ms(level):
    errs = [
        detect_braking_onset(df) - t
        for df, t in (_measured_run(level, s, motor_cut=False) for s in range(8))
    ]
    assert np.abs(errs).max() <= 0.015


def test_onset_from_wheel_speeds_when_no_ax():
    errs = []
    for seed in range(8):
        df, t_true = _measured_run("medium", seed)
        errs.append(detect_braking_onset(df.drop(columns=["ax_deck_mps2"])) - t_true)
    assert np.abs(errs).max() <= 0.015


def test_onset_from_brake_rising_edge_is_interpolated():
    t = np.arange(400) / FS
    brake = np.zeros_like(t)
    brake[201] = 0.5  # sample at 1.005 s half-way up, full from 1.010 s
    brake[202:] = 1.0
    df = pd.DataFrame({"time_s": t, "brake": brake, "ax_deck_mps2": 0.0})
    # crossing of 0.05 between t[200] = 1.000 (0) and t[201] = 1.005 (0.5): 1.000 + 0.1 * 5 ms
    assert detect_braking_onset(df) == pytest.approx(1.0005, abs=1e-12)


def test_onset_brake_channel_preferred_over_ax():
    df, t_true = _measured_run("medium", 3, with_brake=True)
    # The sampled 0->1 step gives an edge within one sample period of the true command time.
    assert abs(detect_braking_onset(df, method="brake") - t_true) <= 1.0 / FS
    assert detect_braking_onset(df) == detect_braking_onset(df, method="brake")


def test_onset_raises_without_braking():
    rng = np.random.default_rng(1)
    t = np.arange(600) / FS
    df = pd.DataFrame({"time_s": t, "ax_deck_mps2": rng.normal(0, 0.05, len(t))})
    with pytest.raises(ValueError, match="no braking"):
        detect_braking_onset(df)


def _constant_decel_run(a: float = 3.0, t_b: float = 1.0, v0: float = 6.94) -> pd.DataFrame:
    t = np.arange(int(5.0 * FS)) / FS
    v = np.clip(v0 - a * np.clip(t - t_b, 0, None), 0, None)
    return pd.DataFrame(
        {"time_s": t, "speed_mps": v, "omega_front_radps": v / 0.1, "omega_rear_radps": v / 0.1}
    )


@pytest.mark.parametrize("drop_speed", [False, True])
def test_trim_stop_cuts_after_standstill_plus_margin(drop_speed):
    df = _constant_decel_run()
    if drop_speed:
        df = df.drop(columns=["speed_mps"])  # wheels: 2 rad/s * 0.1 m = the same 0.2 m/s
    out = trim_stop(df, 1.0, margin_s=0.2)
    t_stop = 1.0 + (6.94 - 0.2) / 3.0  # v = v0 - a (t - t_b) reaches 0.2 m/s
    assert out["time_s"].iloc[-1] == pytest.approx(t_stop + 0.2, abs=1.0 / FS)
    assert len(out) < len(df) and len(df) == 1000  # input untouched
    pd.testing.assert_frame_equal(out, df.iloc[: len(out)])


def test_trim_stop_without_standstill_returns_copy():
    df = _constant_decel_run(a=0.5)  # 6.94 m/s, 0.5 m/s^2, 4 s: never stops
    out = trim_stop(df, 1.0)
    pd.testing.assert_frame_equal(out, df)
    assert out is not df


def test_align_body_to_vehicle_shifts_and_trims():
    t = np.arange(400) / FS
    off = 0.0123
    f = 1.0
    df = pd.DataFrame(
        {
            "time_s": t,
            "ax_deck_mps2": np.cos(t),
            # body stamp t = vehicle time + off: logged value at t is the truth at t - off
            "gyro_trunk_y_radps": np.sin(2 * np.pi * f * (t - off)),
        }
    )
    out = align_body_to_vehicle(df, off)
    # rows with t + off beyond the last stamp are dropped: ceil(0.0123 / 0.005) = 3 rows
    assert len(out) == len(df) - 3
    assert out["time_s"].iloc[-1] == pytest.approx(t[-4])
    truth = np.sin(2 * np.pi * f * out["time_s"].to_numpy())
    bound = (2 * np.pi * f) ** 2 * (1 / FS) ** 2 / 8  # linear-interpolation error bound
    assert np.abs(out["gyro_trunk_y_radps"].to_numpy() - truth).max() <= bound
    np.testing.assert_array_equal(out["ax_deck_mps2"], df["ax_deck_mps2"].iloc[:-3])
    assert not out.isna().any().any()


def test_align_negative_offset_trims_the_start():
    t = np.arange(100) / FS
    df = pd.DataFrame({"time_s": t, "gyro_shank_x_radps": t})  # a ramp interpolates exactly
    out = align_body_to_vehicle(df, -0.01)
    assert out["time_s"].iloc[0] == pytest.approx(0.01)  # t + off >= 0 from the third row
    np.testing.assert_allclose(out["gyro_shank_x_radps"], out["time_s"] - 0.01, atol=1e-15)
