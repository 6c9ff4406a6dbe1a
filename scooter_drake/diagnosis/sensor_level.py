"""The sensor error model a residual is judged against.

:func:`sensor_noise` gives the rig's :class:`~scooter_drake.runs.sensors.ChannelNoise` of each
run-format signal (:data:`scooter_drake.schema.SIGNALS`); :func:`noise_model` turns one into
the expected sample sd [signal unit] (white noise plus quantisation) and the bias tolerance.
Pure Python (the sensor configuration is imported on first use).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from scooter_drake.schema import SIGNALS

from ._signals import finite_scalar

__all__ = ["noise_model", "sensor_noise"]


def sensor_noise(signals: Sequence[str], config=None) -> dict:
    """The sensor error model of each signal, as ``residual_structure(noise_sd=...)`` takes it.

    Parameters
    ----------
    signals : sequence of str
        Run-format signal names.
    config : scooter_drake.runs.sensors.SensorConfig, optional
        Default: the virtual rig's defaults (AHRS accelerometer, Opal gyroscope, inductive
        tachometer).

    Returns
    -------
    dict of str to ChannelNoise
        Only the signals that have a sensor model (commands and speed are noise-free).
    """
    from scooter_drake.runs.sensors import SensorConfig

    config = config or SensorConfig()
    out = {}
    for name in signals:
        model = config.channel(name) if name in SIGNALS else None
        if model is not None:
            out[name] = model
    return out


def noise_model(value) -> tuple[float, float]:
    """(expected sample noise sd, bias tolerance) of a ChannelNoise or a plain sd."""
    if hasattr(value, "noise_sd") and hasattr(value, "quantisation_step"):
        sd = math.sqrt(value.noise_sd**2 + value.quantisation_step**2 / 12.0)
        tol = abs(value.bias) + 3.0 * value.bias_sd
        return sd, tol
    sd = finite_scalar(value, "noise_sd value")
    if sd < 0:
        raise ValueError(f"noise sd must be >= 0, got {sd}")
    return sd, 0.0
