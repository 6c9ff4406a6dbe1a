"""Measured runs: file format, reading/writing, validation, processing and sensor models.

Everything here works without the Drake simulator.  See ``docs/run-format.md``.
"""

from .check import check_path
from .format import (
    SIGNALS,
    TIME,
    Run,
    RunFormatError,
    RunMetadata,
)
from .io import read_dataset, read_metadata, read_run, write_run
from .processing import align_body_to_vehicle, detect_braking_onset, lowpass, trim_stop
from .sensors import (
    ChannelNoise,
    RunDraw,
    RunVariation,
    SensorConfig,
    apply_sensors,
    draw_run_variation,
)

__all__ = [
    "SIGNALS",
    "TIME",
    "ChannelNoise",
    "Run",
    "RunDraw",
    "RunFormatError",
    "RunMetadata",
    "RunVariation",
    "SensorConfig",
    "align_body_to_vehicle",
    "apply_sensors",
    "check_path",
    "detect_braking_onset",
    "draw_run_variation",
    "lowpass",
    "read_dataset",
    "read_metadata",
    "read_run",
    "trim_stop",
    "write_run",
]
