"""Tests of the residual analysis (scooter_drake.diagnosis.residuals) on synthetic signals.

A synthetic maneuver with known phase times (standstill 0-10 s, throttle ramp from 10 s,
speed rising at 1 m/s^2 to 6.94 m/s at 16.94 s, cruise, braking at t_b = 25 s at 3 m/s^2,
rear-wheel lock 25.6-26.9 s, stop at 27.313 s) gives the model states; residuals are Gaussian
noise at a sensor's sd plus one known structure each.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from scooter_drake.diagnosis.features import correlation_features
from scooter_drake.diagnosis.phases import PHASES, PhaseThresholds, phase_labels
from scooter_drake.diagnosis.residual_structure import residual_structure
from scooter_drake.diagnosis.residuals import aligned_simulation, residual_report, residual_series
from scooter_drake.diagnosis.sensor_level import sensor_noise
from scooter_drake.diagnosis.significance import effective_sample_size, ljung_box
from scooter_drake.runs.sensors import ahrs_accelerometer

FS = 200.0
T_B = 25.0
SD = 0.03  # sensor noise sd of the synthetic residuals [signal unit]
V_CRUISE = 6.94
DECEL = 3.0
T_STOP = T_B + V_CRUISE / DECEL  # 27.313 s


def maneuver(fs: float = FS, t_b: float = T_B, t_end: float = 32.0) -> pd.DataFrame:
    """Simulated-looking frame of the synthetic maneuver (see the module docstring)."""
    t = np.arange(0.0, t_end, 1.0 / fs)
    tb_rel = t - t_b
    v = np.where(t < 10, 0.0, np.minimum(V_CRUISE, 1.0 * (t - 10)))
    v = np.where(t >= t_b, np.maximum(0.0, V_CRUISE - DECEL * tb_rel), v)
    throttle = np.where(t < 10, 0.0, np.where(t < t_b, np.minimum(1.0, (t - 10) / 5), 0.0))
    brake = (t >= t_b).astype(float)
    lock = (tb_rel >= 0.6) & (tb_rel < 1.9)
    omega = v / 0.11
    braking = t >= t_b
    decay = np.exp(-np.maximum(tb_rel, 0.0))
    rng = np.random.default_rng(123)  # independent wiggles so the features are not collinear
    return pd.DataFrame(
        {
            "time_s": t,
            "throttle": throttle,
            "brake": brake,
            "speed_mps": v,
            "pitch_deck_rad": 0.01
            * braking
            * np.exp(-3 * np.maximum(tb_rel, 0))
            * np.sin(12 * tb_rel),
            "omega_front_radps": omega,
            "omega_rear_radps": np.where(lock, 0.0, omega),
            "slip_front": -0.05 * braking * (v > 0) + 0.002 * np.sin(0.7 * t),
            "slip_rear": np.where(lock, -1.0, 0.0) + 0.001 * rng.standard_normal(len(t)),
            "fz_front_N": 400 + 150 * braking * decay + 5 * np.sin(0.3 * t),
            "fz_rear_N": 500 - 150 * braking * decay + 5 * np.cos(0.45 * t),
        }
    )


@pytest.fixture(scope="module")
def sim() -> pd.DataFrame:
    return maneuver()


@pytest.fixture(scope="module")
def context(sim):
    """(time, phases, features) of the synthetic maneuver."""
    return sim["time_s"].to_numpy(), phase_labels(sim, T_B), correlation_features(sim)


def structure(residual: np.ndarray, context, noise=SD, name="ax_deck_mps2"):
    t, phases, features = context
    frame = pd.DataFrame({"time_s": t, name: residual})
    return residual_structure(frame, t, phases, features, {name: noise}, FS)


# --------------------------------------------------------------------------------------------
# residual series
# --------------------------------------------------------------------------------------------
def test_residual_series_aligns_on_each_runs_onset():
    """Sim at 1 kHz with t_b = 25 s; measured at 200 Hz, t_b = 3.1234 s, offset +0.5."""
    t_sim = np.arange(0.0, 30.0, 0.001)
    sim = pd.DataFrame({"time_s": t_sim, "ax_deck_mps2": np.sin(t_sim - 25.0)})
    t_meas = np.arange(0.0, 8.0, 1 / FS)
    tb_meas = 3.1234
    meas = pd.DataFrame({"time_s": t_meas, "ax_deck_mps2": np.sin(t_meas - tb_meas) + 0.5})
    res = residual_series(meas, sim, ["ax_deck_mps2"], tb_meas, 25.0)
    assert list(res.columns) == ["time_s", "t_rel_s", "ax_deck_mps2"]
    np.testing.assert_allclose(res["ax_deck_mps2"], 0.5, atol=1e-6)  # linear interp. of sin
    # the whole overlap: measured t - t_b covers [-3.12, 4.88], inside the sim's [-25, 5]
    assert len(res) == len(t_meas)
    np.testing.assert_allclose(res["t_rel_s"], t_meas - tb_meas)
    assert res.attrs["t_b_s"] == tb_meas


def test_residual_series_keeps_only_the_overlap():
    t = np.arange(0.0, 10.0, 0.005)
    sim = pd.DataFrame({"time_s": t, "speed_mps": t})
    meas = pd.DataFrame({"time_s": t, "speed_mps": t})
    res = residual_series(meas, sim, None, 6.0, 5.0)  # sim t - t_b in [-5, 5], meas [-6, 4]
    assert res["t_rel_s"].min() >= -5.0 - 1e-9
    assert res["t_rel_s"].max() == pytest.approx(t[-1] - 6.0)
    np.testing.assert_allclose(res["speed_mps"], 1.0)  # measured t = sim t + 1


def test_aligned_simulation_carries_states(sim):
    meas = sim[["time_s", "speed_mps"]].iloc[::2].reset_index(drop=True)
    al = aligned_simulation(meas, sim, T_B, T_B)
    np.testing.assert_allclose(al["slip_rear"], sim["slip_rear"].iloc[::2].to_numpy())
    assert al.attrs["t_b_s"] == T_B


@pytest.mark.parametrize(
    ("meas", "sim", "match"),
    [
        ({"time_s": [0, 1, 2]}, {"time_s": [0, 1, 2], "ax_deck_mps2": [0, 0, 0]}, "lacks"),
        (
            {"time_s": [0, 1, 2], "ax_deck_mps2": [0, np.nan, 0]},
            {"time_s": [0, 1, 2], "ax_deck_mps2": [0, 0, 0]},
            "NaN",
        ),
        (
            {"time_s": [0, 2, 1], "ax_deck_mps2": [0, 0, 0]},
            {"time_s": [0, 1, 2], "ax_deck_mps2": [0, 0, 0]},
            "increasing",
        ),
        (
            {"time_s": [0, 1, 2], "ax_deck_mps2": [0, 0, 0]},
            {"time_s": [10, 11, 12], "ax_deck_mps2": [0, 0, 0]},
            "overlap",
        ),
    ],
)
def test_residual_series_errors(meas, sim, match):
    t_b_sim = 0.0 if match != "overlap" else -100.0
    with pytest.raises(ValueError, match=match):
        residual_series(pd.DataFrame(meas), pd.DataFrame(sim), ["ax_deck_mps2"], 0.0, t_b_sim)


# --------------------------------------------------------------------------------------------
# phases
# --------------------------------------------------------------------------------------------
def _span(t, phases, name):
    m = phases.to_numpy() == name
    return t[m].min(), t[m].max()


def test_phase_labels_on_known_maneuver(sim):
    t = sim["time_s"].to_numpy()
    ph = phase_labels(sim, T_B)
    assert list(ph.cat.categories) == list(PHASES)
    assert set(ph.unique()) == set(PHASES)
    dt = 1 / FS
    lo, hi = _span(t, ph, "standstill")
    assert lo == 0.0 and hi == pytest.approx(10.0, abs=0.1)  # throttle on, v = 0 until 10 s
    lo, hi = _span(t, ph, "acceleration")
    assert lo == pytest.approx(10.0, abs=0.1) and hi == pytest.approx(16.94, abs=0.15)
    lo, hi = _span(t, ph, "cruise")
    assert lo == pytest.approx(16.94, abs=0.15) and hi == pytest.approx(T_B - dt)
    lo, hi = _span(t, ph, "braking onset")
    assert lo == T_B and hi == pytest.approx(T_B + 0.3 - dt)
    lo, hi = _span(t, ph, "lock")
    assert lo == pytest.approx(T_B + 0.6) and hi == pytest.approx(T_B + 1.9 - dt)
    lo, hi = _span(t, ph, "stop")
    assert lo == pytest.approx(T_STOP, abs=0.02) and hi == t[-1]
    braking = t[ph.to_numpy() == "braking"]
    assert braking.min() == pytest.approx(T_B + 0.3) and braking.max() < T_STOP


def test_phase_labels_without_commands_or_wheels(sim):
    ph = phase_labels(sim[["time_s", "speed_mps"]], T_B)
    t = sim["time_s"].to_numpy()
    assert "lock" not in set(ph)
    assert _span(t, ph, "standstill")[1] == pytest.approx(10.0, abs=0.1)
    # thresholds: a 1 s onset
    ph = phase_labels(sim, T_B, PhaseThresholds(onset_s=1.0))
    assert _span(t, ph, "braking onset")[1] == pytest.approx(T_B + 1.0 - 1 / FS)


def test_phase_labels_errors(sim):
    with pytest.raises(ValueError, match="speed_mps"):
        phase_labels(sim[["time_s"]], T_B)
    with pytest.raises(ValueError, match="t_b"):
        phase_labels(sim, float("nan"))
    with pytest.raises(ValueError, match="onset_s"):
        PhaseThresholds(onset_s=-1.0)


# --------------------------------------------------------------------------------------------
# statistics helpers
# --------------------------------------------------------------------------------------------
def test_ljung_box_and_effective_sample_size():
    rng = np.random.default_rng(0)
    e = rng.standard_normal(5000)
    ar = np.zeros_like(e)
    for k in range(1, len(e)):
        ar[k] = 0.8 * ar[k - 1] + e[k]
    assert ljung_box(e)[1] > 0.01
    assert ljung_box(ar)[1] < 1e-10
    assert effective_sample_size(e) > 0.8 * len(e)
    # AR(1): n (1 - phi) / (1 + phi) = n / 9
    assert effective_sample_size(ar) == pytest.approx(len(e) / 9, rel=0.35)


# --------------------------------------------------------------------------------------------
# structure verdicts
# --------------------------------------------------------------------------------------------
def test_pure_noise_is_white_at_sensor_level(context):
    r = np.random.default_rng(1).normal(0.0, SD, len(context[0]))
    rep = structure(r, context)
    row = rep.signals.iloc[0]
    assert row["verdict"] == "white noise at the sensor level"
    assert row["verdict_class"] == "white"
    assert row["sd_ratio"] == pytest.approx(1.0, abs=0.05)
    assert row["ljung_box_p"] > 0.01
    assert not rep.correlations["significant"].any()
    assert rep.frequencies.empty


def test_significant_bias(context):
    n = len(context[0])
    r = np.random.default_rng(2).normal(0.0, SD, n) + 8 * SD / np.sqrt(n)  # t ~ 8
    row = structure(r, context).signals.iloc[0]
    assert row["verdict"].startswith("structured: bias")
    assert row["primary_reason"].startswith("bias")
    assert row["mean_p"] < 1e-6


def test_bias_within_the_sensors_bias_is_white(context):
    model = ahrs_accelerometer()  # bias 0.02 m/s^2, sd 0.03 m/s^2, 4.8e-3 m/s^2 LSB
    r = np.random.default_rng(3).normal(model.bias, model.noise_sd, len(context[0]))
    row = structure(r, context, noise=model).signals.iloc[0]
    assert row["verdict_class"] == "white"
    assert row["verdict"].startswith("white noise at the sensor level")
    assert "within the sensor's bias" in row["verdict"]


def test_two_hertz_oscillation(context):
    t = context[0]
    r = np.random.default_rng(4).normal(0.0, SD, len(t)) + 2 * SD * np.sin(2 * np.pi * 2.0 * t)
    rep = structure(r, context)
    row = rep.signals.iloc[0]
    assert row["verdict"].startswith("structured: dominant frequency 2 Hz")
    assert row["dominant_frequency_hz"] == pytest.approx(2.0, abs=0.02)
    share = rep.frequencies["power_share"].iloc[0]
    assert share == pytest.approx(2.0 / 3.0, abs=0.05)  # 2 sd^2 of 3 sd^2


def test_speed_squared_driver(context, sim):
    v = sim["speed_mps"].to_numpy()
    r = np.random.default_rng(5).normal(0.0, SD, len(v)) + 0.002 * v**2
    rep = structure(r, context)
    row = rep.signals.iloc[0]
    assert row["primary_reason"].startswith("correlated with speed^2")
    assert row["verdict"].startswith("structured: correlated with speed^2")
    assert rep.correlations.iloc[0]["feature"] == "speed^2"


def test_onset_residual_lives_in_braking_onset(context):
    t = context[0]
    tb = t - T_B
    bump = 0.5 * np.where((tb >= 0) & (tb < 0.3), np.sin(np.pi * tb / 0.3), 0.0)
    r = np.random.default_rng(6).normal(0.0, SD, len(t)) + bump
    rep = structure(r, context)
    row = rep.signals.iloc[0]
    assert row["verdict_class"] == "structured"
    assert row["dominant_phase"] == "braking onset"
    phases = rep.phases.set_index("phase")
    assert phases["ss_share"].idxmax() == "braking onset"
    assert phases.loc["braking onset", "ss_share"] > 0.5
    assert phases["ss_share"].sum() == pytest.approx(1.0)
    assert "energy concentrated in 'braking onset'" in row["verdict"]


def test_correlation_ranking_puts_true_driver_first(context, sim):
    slip = sim["slip_rear"].to_numpy()
    r = np.random.default_rng(7).normal(0.0, SD, len(slip)) - 0.05 * slip
    rep = structure(r, context)
    corr = rep.correlations
    assert corr.iloc[0]["feature"] == "slip_rear"
    assert corr.iloc[0]["rank"] == 1 and corr.iloc[0]["significant"]
    assert list(corr["r"].abs()) == sorted(corr["r"].abs(), reverse=True)
    assert rep.signals.iloc[0]["top_feature"] == "slip_rear"


def test_excess_white_noise_is_reported(context):
    r = np.random.default_rng(8).normal(0.0, 2 * SD, len(context[0]))
    row = structure(r, context).signals.iloc[0]
    assert row["verdict_class"] == "white above sensor"
    assert row["sd_ratio"] == pytest.approx(2.0, abs=0.1)


def test_several_signals_and_summary(context, sim):
    t, phases, features = context
    rng = np.random.default_rng(9)
    frame = pd.DataFrame(
        {
            "time_s": t,
            "t_rel_s": t - T_B,
            "ax_deck_mps2": rng.normal(0, SD, len(t)),
            "gyro_trunk_y_radps": rng.normal(0, 0.007, len(t)) + 0.01 * np.sin(2 * np.pi * 3 * t),
        }
    )
    noise = sensor_noise(["ax_deck_mps2", "gyro_trunk_y_radps", "brake"])
    assert set(noise) == {"ax_deck_mps2", "gyro_trunk_y_radps"}
    frame["ax_deck_mps2"] += noise["ax_deck_mps2"].bias
    frame["gyro_trunk_y_radps"] += noise["gyro_trunk_y_radps"].bias
    rep = residual_structure(frame, phases=phases, features=features, noise_sd=noise)
    assert list(rep.signals["signal"]) == ["ax_deck_mps2", "gyro_trunk_y_radps"]
    assert rep.verdict("ax_deck_mps2").startswith("white noise at the sensor level")
    assert rep.verdict("gyro_trunk_y_radps").startswith("structured: dominant frequency 3 Hz")
    text = rep.summarize()
    assert "ax_deck_mps2: white noise" in text and "gyro_trunk_y_radps: structured" in text
    assert set(rep.correlations["signal"]) == {"ax_deck_mps2", "gyro_trunk_y_radps"}


def test_correlation_features_library(sim):
    feats = correlation_features(sim.assign(q_knee_rad=0.1 * sim["speed_mps"]))
    for name in (
        "speed",
        "speed^2",
        "slip_front",
        "slip_rear",
        "fz_front",
        "fz_rear",
        "brake",
        "brake(t-10ms)",
        "brake(t-20ms)",
        "brake(t-50ms)",
        "brake(t-100ms)",
        "pitch_deck",
        "pitch_rate",
        "q_knee_rad",
    ):
        assert name in feats.columns, name
    assert "omega_front_radps" not in feats.columns
    t = sim["time_s"].to_numpy()
    delayed = feats["brake(t-50ms)"].to_numpy()
    assert t[np.argmax(delayed > 0.5)] == pytest.approx(T_B + 0.05)
    np.testing.assert_allclose(feats["speed^2"], sim["speed_mps"] ** 2)


def test_residual_structure_errors(context):
    t, phases, features = context
    r = pd.DataFrame({"time_s": t, "x": np.zeros(len(t))})
    with pytest.raises(ValueError, match="phases"):
        residual_structure(r, phases=phases[:-1])
    with pytest.raises(ValueError, match="features"):
        residual_structure(r, features=features.iloc[:-1])
    with pytest.raises(ValueError, match="NaN"):
        residual_structure(r.assign(x=np.where(t > 5, np.nan, 0.0)))
    with pytest.raises(ValueError, match="samples"):
        residual_structure(r, time=t[:-1])
    with pytest.raises(ValueError, match="uniformly"):
        residual_structure(r, time=t**1.01)
    with pytest.raises(ValueError, match="time"):
        residual_structure(pd.Series(np.zeros(100), name="x"))


def test_residual_report_one_call(sim):
    """A PreparedRun-like run on its own clock (t_b = 5 s) against the simulation (t_b = 25 s)."""
    from types import SimpleNamespace

    t = sim["time_s"].to_numpy()
    v = sim["speed_mps"].to_numpy()
    full = sim.assign(
        ax_deck_mps2=np.gradient(v, t), gyro_trunk_y_radps=np.gradient(sim["pitch_deck_rad"], t)
    )
    rng = np.random.default_rng(11)
    keep = t >= 20.0  # the measured record starts in the cruise
    meas = pd.DataFrame(
        {
            "time_s": t[keep] - 20.0,
            "ax_deck_mps2": full["ax_deck_mps2"].to_numpy()[keep]
            + 0.02  # the AHRS bias
            + 0.05 * (v[keep] / V_CRUISE) ** 2
            + rng.normal(0.0, 0.03, keep.sum()),
            "gyro_trunk_y_radps": full["gyro_trunk_y_radps"].to_numpy()[keep]
            + 0.005  # the Opal bias
            + rng.normal(0.0, 0.007, keep.sum()),
        }
    )
    run = SimpleNamespace(run_id="r1", data=meas, t_brake_s=T_B - 20.0)
    table, report = residual_report(
        run, full, ["ax_deck_mps2", "gyro_trunk_y_radps", "brake"], T_B, return_report=True
    )
    verdicts = dict(zip(table["signal"], table["verdict"], strict=True))
    assert verdicts["ax_deck_mps2"].startswith("structured: correlated with speed")
    assert verdicts["gyro_trunk_y_radps"].startswith("white noise at the sensor level")
    assert report.phases["phase"].isin(PHASES).all()
    assert len(pd.concat([table, residual_report(run, full, None, T_B)])) == 4
