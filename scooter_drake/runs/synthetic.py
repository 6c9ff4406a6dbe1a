"""Clean synthetic braking runs with a known onset, for tests, demos and detector tuning.

The model is kinematic, not dynamic (no Drake): cruise at constant speed, then at ``t_b`` the
motor thrust is cut (a small coast-down deceleration step) and the brake deceleration rises
with a raised-cosine ramp, optionally overshooting with a decaying transient spike, until the
scooter stops; the rider then readjusts (random body motion, small deck jolts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .format import GYRO_SIGNALS, TIME, RunMetadata

__all__ = ["BrakingProfile", "LEVEL_DECELERATION_MPS2", "example_run", "synthetic_braking_run"]

LEVEL_DECELERATION_MPS2 = {"light": 1.5, "medium": 3.0, "heavy": 5.0}
"""Typical plateau deceleration of the three named braking levels [m/s^2]."""


@dataclass(frozen=True)
class BrakingProfile:
    """Shape of the longitudinal deceleration of a synthetic stop.

    Parameters
    ----------
    t_brake_s : float
        Braking onset (motor cut and brake command) [s].
    deceleration_mps2 : float
        Plateau deceleration, positive [m/s^2].
    ramp_s : float
        Rise time of the brake deceleration (raised cosine, 0 -> 100 %) [s].
    brake_delay_s : float
        Delay between the command and the start of the brake ramp [s].
    motor_cut_mps2 : float
        Deceleration step when the motor thrust is cut at ``t_b`` [m/s^2].
    spike_mps2 : float
        Peak of an extra transient deceleration at the end of the ramp [m/s^2].
    spike_tau_s : float
        Decay time constant of that transient [s].
    initial_speed_mps : float
        Cruise speed [m/s].
    wheel_radius_m : float
        Wheel radius for the wheel speeds [m].
    """

    t_brake_s: float = 1.5
    deceleration_mps2: float = 3.0
    ramp_s: float = 0.03
    brake_delay_s: float = 0.0
    motor_cut_mps2: float = 0.27
    spike_mps2: float = 0.0
    spike_tau_s: float = 0.02
    initial_speed_mps: float = 6.94
    wheel_radius_m: float = 0.1


def _deceleration(t: np.ndarray, p: BrakingProfile) -> np.ndarray:
    """Deceleration demand (positive) [m/s^2] before the standstill clamp."""
    dt = t - p.t_brake_s
    a = np.where(dt >= 0, p.motor_cut_mps2, 0.0)
    tau = (dt - p.brake_delay_s) / p.ramp_s
    ramp = np.where(tau <= 0, 0.0, np.where(tau >= 1, 1.0, 0.5 - 0.5 * np.cos(np.pi * tau)))
    a = a + (p.deceleration_mps2 - p.motor_cut_mps2) * ramp
    ts = dt - p.brake_delay_s - p.ramp_s
    a = a + np.where(ts >= 0, p.spike_mps2 * np.exp(-np.maximum(ts, 0) / p.spike_tau_s), 0.0)
    return a


def synthetic_braking_run(
    profile: BrakingProfile,
    *,
    fs_hz: float = 1000.0,
    duration_s: float | None = None,
    rng: np.random.Generator | None = None,
    with_brake: bool = True,
) -> pd.DataFrame:
    """Generate a clean braking run in the run format (``time_s`` from 0).

    Parameters
    ----------
    profile : BrakingProfile
        Deceleration shape and onset.
    fs_hz : float
        Sampling rate of the clean signals [Hz].
    duration_s : float, optional
        Record length [s]; default: stop time + 1.5 s of readjustment.
    rng : numpy.random.Generator, optional
        Source of the rider's readjustment motion after the stop (default seed 0).
    with_brake : bool
        Include the ``brake`` and ``throttle`` command columns (0/1 steps at ``t_b``).

    Returns
    -------
    pandas.DataFrame
        ``time_s`` [s], ``speed_mps``, ``omega_front_radps``, ``omega_rear_radps`` [rad/s],
        ``ax_deck_mps2`` [m/s^2], ``gyro_*_radps`` [rad/s] and optionally ``throttle``,
        ``brake``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    p = profile
    t_stop_est = p.t_brake_s + p.initial_speed_mps / max(p.deceleration_mps2, 0.1) + 0.3
    if duration_s is None:
        duration_s = t_stop_est + 1.5
    t = np.arange(int(round(duration_s * fs_hz)) + 1) / fs_hz
    a = _deceleration(t, p)
    v = p.initial_speed_mps - np.concatenate(([0.0], np.cumsum(0.5 * (a[1:] + a[:-1])) / fs_hz))
    stopped = v <= 0
    v = np.where(stopped, 0.0, v)
    ax = np.where(stopped, 0.0, -a)
    i_stop = int(np.argmax(stopped)) if stopped.any() else len(t)
    after = np.arange(len(t)) >= i_stop
    # Rider readjustment after the stop: slow random jolts on the deck and the body.
    jolt = 0.3 * np.sin(2 * np.pi * 1.3 * (t - t[min(i_stop, len(t) - 1)]) + rng.uniform(0, 6))
    ax = ax + np.where(after, jolt, 0.0)
    df = pd.DataFrame({TIME: t, "speed_mps": v})
    df["omega_front_radps"] = v / p.wheel_radius_m
    df["omega_rear_radps"] = v / p.wheel_radius_m
    df["ax_deck_mps2"] = ax
    for k, name in enumerate(GYRO_SIGNALS):
        # Pitch-forward response of the body to the deceleration plus a readjustment sway.
        gain = 0.02 * (1 + k % 5) * (1 if name.endswith("_y_radps") else 0.3)
        sway = 0.2 * np.sin(2 * np.pi * 0.8 * t + k) * after
        df[name] = gain * (-ax) + sway
    if with_brake:
        df["throttle"] = np.where(t < p.t_brake_s, 0.4, 0.0)
        df["brake"] = np.where(t >= p.t_brake_s, 1.0, 0.0)
    return df


def example_run(
    n_samples: int = 100, fs_hz: float = 200.0, seed: int = 0
) -> tuple[pd.DataFrame, RunMetadata]:
    """A small valid run with every column (random but plausible values) and its metadata.

    Parameters
    ----------
    n_samples : int
        Number of samples.
    fs_hz : float
        Sampling rate [Hz].
    seed : int
        Seed of the random values.

    Returns
    -------
    tuple of (pandas.DataFrame, RunMetadata)
        Data (``time_s = k / fs_hz``) and metadata (``run_id="r1"``, medium, repetition 1,
        80 kg, no trigger offset).
    """
    from .format import SIGNALS

    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) / fs_hz
    data: dict[str, np.ndarray] = {TIME: t}
    for name in SIGNALS:
        if name.startswith("omega_"):
            data[name] = 69.4 + rng.normal(0, 0.5, n_samples)
        elif name.startswith("gyro_"):
            data[name] = rng.normal(0, 0.3, n_samples)
        elif name in ("throttle", "brake"):
            data[name] = rng.uniform(0, 1, n_samples)
        elif name == "speed_mps":
            data[name] = 6.94 + rng.normal(0, 0.05, n_samples)
        else:
            data[name] = rng.normal(0, 1.0, n_samples)
    meta = RunMetadata(
        run_id="r1",
        braking_level="medium",
        repetition=1,
        sampling_rate_hz=fs_hz,
        rider_mass_kg=80.0,
        trigger_offset_s=0.0,
        filtered={"ax_deck_mps2": "butterworth 4th order zero-phase 20 Hz"},
        notes="synthetic example",
        extra={"tyre_pressure_bar": 2.5},
    )
    return pd.DataFrame(data), meta
