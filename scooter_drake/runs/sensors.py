"""Sensor model of the virtual test rig: resampling, bias, white noise, quantisation, clock offset.

Pure numpy/pandas; turns a clean (simulated) DataFrame into what the instrumented scooter would
have logged, in the run format.  Three sensor families are modelled:

* **AHRS accelerometer** (``ax_deck_mps2``; SBG Ellipse-A class on the deck),
* **body IMU gyroscopes** (``gyro_<segment>_<axis>_radps``; APDM Opal class on the rider),
* **inductive tachometers** (``omega_front_radps``, ``omega_rear_radps``).

Commands (``throttle``, ``brake``) and ``speed_mps`` are resampled but left noise-free unless
a per-channel override is configured.  The output time base is the vehicle system's 200 Hz
grid; the body channels are stamped by the body system's clock, offset by ``trigger_offset_s``
(see :class:`~scooter_drake.runs.format.RunMetadata`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .format import BODY_SIGNALS, DECK_SIGNALS, SIGNALS, TIME, WHEEL_SIGNALS

__all__ = [
    "ChannelNoise",
    "RunDraw",
    "RunVariation",
    "SensorConfig",
    "ahrs_accelerometer",
    "apply_sensors",
    "draw_biases",
    "draw_run_variation",
    "inductive_tachometer",
    "opal_gyroscope",
]

G0 = 9.80665  # standard gravity [m/s^2]


@dataclass(frozen=True)
class ChannelNoise:
    """Error model of one sensor channel (all values in the channel's SI unit).

    The measured value is ``quantise(clip(x + b + n))`` with a per-run bias ``b`` drawn once
    from N(``bias``, ``bias_sd``\\ :sup:`2`) (``bias_sd = 0`` gives the fixed bias ``bias``)
    and white noise ``n`` ~ N(0, ``noise_sd``\\ :sup:`2`) independent per sample at the output
    rate.  With quantisation the total noise sd is about
    ``sqrt(noise_sd**2 + step**2 / 12)`` when ``noise_sd`` is not much below ``step``.

    Parameters
    ----------
    noise_sd : float
        White-noise standard deviation per output sample [unit].
    bias : float
        Constant bias, or mean of the per-run bias [unit].
    bias_sd : float
        Standard deviation of the per-run bias draw [unit]; 0 for a fixed bias.
    quantisation_step : float
        Resolution (LSB) [unit]; 0 for no quantisation.
    full_scale : float
        Saturation limit: outputs are clipped to ``[-full_scale, full_scale]`` [unit].
    """

    noise_sd: float = 0.0
    bias: float = 0.0
    bias_sd: float = 0.0
    quantisation_step: float = 0.0
    full_scale: float = math.inf

    def __post_init__(self) -> None:
        for name in ("noise_sd", "bias_sd", "quantisation_step"):
            val = getattr(self, name)
            if not math.isfinite(val) or val < 0:
                raise ValueError(f"ChannelNoise.{name} must be finite and >= 0, got {val!r}")
        if not math.isfinite(self.bias):
            raise ValueError(f"ChannelNoise.bias must be finite, got {self.bias!r}")
        if not self.full_scale > 0:
            raise ValueError(f"ChannelNoise.full_scale must be > 0, got {self.full_scale!r}")


def ahrs_accelerometer() -> ChannelNoise:
    """Default deck accelerometer (SBG Ellipse-A class AHRS), longitudinal axis.

    Reasoning: the datasheet velocity random walk (~57 ug/sqrt(Hz)) alone gives ~0.006 m/s^2
    over the 100 Hz band at 200 Hz, but the deck-mounted unit also sees motor and road
    vibration left after its internal filter, so the effective sample noise is set to
    0.03 m/s^2 (the 0.02-0.05 m/s^2 observed on a moving scooter).  Bias 0.02 m/s^2: a 0.1 deg
    residual mounting tilt already leaks g*sin(0.1 deg) = 0.017 m/s^2 of gravity.  Range
    +/-16 g with a 16-bit output: step 32 g / 2**16 = 4.8e-3 m/s^2.

    Returns
    -------
    ChannelNoise
    """
    return ChannelNoise(
        noise_sd=0.03,
        bias=0.02,
        bias_sd=0.0,
        quantisation_step=32 * G0 / 2**16,
        full_scale=16 * G0,
    )


def opal_gyroscope() -> ChannelNoise:
    """Default body gyroscope axis (APDM Opal class IMU).

    Reasoning: a noise density of ~0.025 deg/s/sqrt(Hz) over a 100 Hz band gives 0.0044 rad/s;
    with strap vibration on the rider 0.007 rad/s is used (middle of 0.005-0.01 rad/s).
    Bias 0.005 rad/s: residual after the still-period calibration.  Range +/-2000 deg/s
    = +/-34.9 rad/s with 16-bit samples: step 4000 deg/s / 2**16 = 1.07e-3 rad/s.

    Returns
    -------
    ChannelNoise
    """
    full_scale = math.radians(2000.0)
    return ChannelNoise(
        noise_sd=0.007,
        bias=0.005,
        bias_sd=0.0,
        quantisation_step=2 * full_scale / 2**16,
        full_scale=full_scale,
    )


def inductive_tachometer() -> ChannelNoise:
    """Default wheel-speed channel (inductive pick-up on a toothed disc / motor poles).

    Reasoning: the pulse-period measurement resolves the wheel speed in steps of about
    0.05 rad/s at cruising speed and tooth-edge timing jitter adds ~0.02 rad/s of white noise.
    A pulse counter has no offset, so the bias is 0.  Range 300 rad/s (108 km/h at r = 0.1 m).

    Returns
    -------
    ChannelNoise
    """
    return ChannelNoise(
        noise_sd=0.02, bias=0.0, bias_sd=0.0, quantisation_step=0.05, full_scale=300.0
    )


@dataclass
class SensorConfig:
    """Sensor models of the virtual test rig.

    Parameters
    ----------
    sampling_rate_hz : float
        Output (measurement) rate [Hz]; both acquisition systems log at this rate.
    accelerometer : ChannelNoise
        Model of ``ax_deck_mps2`` [m/s^2].
    gyroscope : ChannelNoise
        Model of every ``gyro_*_radps`` channel [rad/s] (bias drawn per channel).
    tachometer : ChannelNoise
        Model of ``omega_front_radps`` and ``omega_rear_radps`` [rad/s].
    overrides : dict of str to ChannelNoise
        Per-channel models replacing the family default (also for ``speed_mps``,
        ``throttle``, ``brake`` which are otherwise noise-free).
    """

    sampling_rate_hz: float = 200.0
    accelerometer: ChannelNoise = field(default_factory=ahrs_accelerometer)
    gyroscope: ChannelNoise = field(default_factory=opal_gyroscope)
    tachometer: ChannelNoise = field(default_factory=inductive_tachometer)
    overrides: dict[str, ChannelNoise] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sampling_rate_hz) and self.sampling_rate_hz > 0):
            raise ValueError(f"sampling_rate_hz must be > 0, got {self.sampling_rate_hz!r}")
        for name in self.overrides:
            if name not in SIGNALS:
                raise ValueError(f"override for unknown channel {name!r}")

    def channel(self, name: str) -> ChannelNoise | None:
        """Return the model of column ``name`` (``None``: noise-free pass-through)."""
        if name in self.overrides:
            return self.overrides[name]
        if name in DECK_SIGNALS:
            return self.accelerometer
        if name in BODY_SIGNALS:
            return self.gyroscope
        if name in WHEEL_SIGNALS:
            return self.tachometer
        return None


def draw_biases(
    config: SensorConfig, channels: list[str], rng: np.random.Generator
) -> dict[str, float]:
    """Draw the per-run bias of every modelled channel.

    One standard-normal draw is taken per channel with ``bias_sd > 0``, in the order of
    ``channels``; fixed biases take no draw.

    Parameters
    ----------
    config : SensorConfig
    channels : list of str
        Channel names.
    rng : numpy.random.Generator

    Returns
    -------
    dict of str to float
        Bias per modelled channel [channel unit].
    """
    out: dict[str, float] = {}
    for name in channels:
        model = config.channel(name)
        if model is None:
            continue
        b = model.bias
        if model.bias_sd > 0:
            b += model.bias_sd * float(rng.standard_normal())
        out[name] = b
    return out


def _measurement_grid(t: np.ndarray, fs: float) -> np.ndarray:
    n = int(math.floor((t[-1] - t[0]) * fs + 1e-9)) + 1
    return t[0] + np.arange(n) / fs


def _corrupt(x: np.ndarray, model: ChannelNoise, bias: float, rng: np.random.Generator):
    y = x + bias
    if model.noise_sd > 0:
        y = y + rng.normal(0.0, model.noise_sd, size=len(y))
    if model.quantisation_step > 0:
        y = model.quantisation_step * np.round(y / model.quantisation_step)
    return np.clip(y, -model.full_scale, model.full_scale)


def apply_sensors(
    clean_df: pd.DataFrame,
    config: SensorConfig,
    rng: np.random.Generator,
    trigger_offset_s: float = 0.0,
) -> pd.DataFrame:
    """Turn clean signals into measured ones on the measurement grid.

    Steps: (1) grid ``t_k = t_0 + k / fs`` over the clean record (vehicle clock);
    (2) vehicle channels are linearly interpolated at ``t_k``; body channels (``gyro_*``) are
    stamped by the body clock, so the sample logged at stamp ``t_k`` is the truth at vehicle
    time ``t_k - trigger_offset_s``; rows whose body sample time falls outside the clean record
    are dropped (output stays NaN-free); (3) per channel: add the per-run bias
    (:func:`draw_biases`), white noise, quantise, clip to full scale.
    Only known run-format columns are kept; others are dropped.

    Random numbers are drawn in a fixed order (biases, then noise per channel in canonical
    order), so the same generator state gives an identical output.

    Parameters
    ----------
    clean_df : pandas.DataFrame
        ``time_s`` [s] (strictly increasing; any rate, e.g. 200 or 500 Hz) and SI signal
        columns of the noise-free simulation.
    config : SensorConfig
        Sensor models and output rate.
    rng : numpy.random.Generator
        Source of the bias draws and noise.
    trigger_offset_s : float
        Body clock offset [s]: ``t_body = t_vehicle + trigger_offset_s``.

    Returns
    -------
    pandas.DataFrame
        ``time_s`` plus the measured channels (canonical order); ``attrs["sensor_biases"]``
        holds the biases used [channel units].

    Raises
    ------
    ValueError
        No ``time_s``, non-increasing time, or the offset leaves no overlapping sample.
    """
    if TIME not in clean_df.columns:
        raise ValueError("clean_df needs a 'time_s' column [s]")
    t = clean_df[TIME].to_numpy(dtype=np.float64)
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("clean_df time_s must be strictly increasing with >= 2 samples")
    channels = [c for c in SIGNALS if c in clean_df.columns]
    grid = _measurement_grid(t, config.sampling_rate_hz)
    keep = np.ones(len(grid), dtype=bool)
    if any(c in BODY_SIGNALS for c in channels):
        body_t = grid - trigger_offset_s
        keep = (body_t >= t[0] - 1e-12) & (body_t <= t[-1] + 1e-12)
        if not keep.any():
            raise ValueError(f"trigger_offset_s={trigger_offset_s} leaves no overlapping sample")
    grid = grid[keep]
    biases = draw_biases(config, channels, rng)
    out: dict[str, np.ndarray] = {TIME: grid}
    for name in channels:
        x = clean_df[name].to_numpy(dtype=np.float64)
        at = grid - trigger_offset_s if name in BODY_SIGNALS else grid
        y = np.interp(at, t, x)
        model = config.channel(name)
        out[name] = y if model is None else _corrupt(y, model, biases[name], rng)
    df = pd.DataFrame(out)
    df.attrs["sensor_biases"] = biases
    return df


@dataclass(frozen=True)
class RunVariation:
    """Run-to-run variation of a virtual data set (standard deviations of Gaussian jitter).

    Parameters
    ----------
    braking_level_sd : float
        Jitter of the brake severity S_b [dimensionless, absolute]; result clipped to [0, 1].
        Default 0.01: a rider repeats a lever position to about 1 % of its travel, i.e. 5 % of
        the light level (0.2).
    onset_time_sd_s : float
        Jitter of the braking onset time [s].
    initial_speed_sd_mps : float
        Jitter of the cruise speed before braking [m/s]; result clipped to >= 0.
    trigger_offset_mean_s : float
        Mean clock offset of the body acquisition system [s]. Default 12 ms: the order of a
        Bluetooth IMU system's latency against a wired logger triggered by the same pulse.
    trigger_offset_sd_s : float
        Jitter of that offset [s].
    """

    braking_level_sd: float = 0.01
    onset_time_sd_s: float = 0.2
    initial_speed_sd_mps: float = 0.3
    trigger_offset_mean_s: float = 0.012
    trigger_offset_sd_s: float = 0.003

    def __post_init__(self) -> None:
        for name in (
            "braking_level_sd",
            "onset_time_sd_s",
            "initial_speed_sd_mps",
            "trigger_offset_sd_s",
        ):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"RunVariation.{name} must be finite and >= 0, got {val!r}")


@dataclass(frozen=True)
class RunDraw:
    """Per-run values drawn by :func:`draw_run_variation`.

    Parameters
    ----------
    braking_level : float
        Brake severity S_b in [0, 1] [dimensionless].
    t_brake_s : float
        Braking onset [s].
    initial_speed_mps : float
        Cruise speed [m/s].
    trigger_offset_s : float
        Body clock offset [s].
    """

    braking_level: float
    t_brake_s: float
    initial_speed_mps: float
    trigger_offset_s: float


def draw_run_variation(
    variation: RunVariation,
    rng: np.random.Generator,
    *,
    braking_level: float,
    t_brake_s: float,
    initial_speed_mps: float,
) -> RunDraw:
    """Draw the values of one run around nominal ones.

    Four standard-normal draws are taken, always in the order level, onset, speed, offset.

    Parameters
    ----------
    variation : RunVariation
    rng : numpy.random.Generator
    braking_level : float
        Nominal S_b in [0, 1] [dimensionless].
    t_brake_s : float
        Nominal braking onset [s].
    initial_speed_mps : float
        Nominal cruise speed [m/s].

    Returns
    -------
    RunDraw
    """
    z = rng.standard_normal(4)
    level = float(np.clip(braking_level + variation.braking_level_sd * z[0], 0.0, 1.0))
    onset = float(t_brake_s + variation.onset_time_sd_s * z[1])
    speed = float(max(0.0, initial_speed_mps + variation.initial_speed_sd_mps * z[2]))
    offset = float(variation.trigger_offset_mean_s + variation.trigger_offset_sd_s * z[3])
    return RunDraw(level, onset, speed, offset)
