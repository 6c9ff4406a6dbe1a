"""A measured run prepared for comparison with the model (paper section 3.1).

The body signals are aligned to the vehicle clock by the trigger offset and low-passed at 20 Hz
(zero phase); the braking onset ``t_b`` is detected from the signals (or taken from the metadata
when asked).
"""

import dataclasses
from collections.abc import Sequence

import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.evaluation.cost import DEFAULT_SIGNALS
from scooter_drake.runs.format import Run
from scooter_drake.runs.processing import align_body_to_vehicle, detect_braking_onset, lowpass
from scooter_drake.schema import BODY_SIGNALS, braking_level_value

BODY_CUTOFF_HZ = 20.0  # the paper's low-pass of the body signals


@dataclasses.dataclass(frozen=True)
class PreparedRun:
    """A measured run ready for comparison: aligned, filtered, with its onset."""

    run_id: str
    braking_level: float  # S_b [-]
    t_brake_s: float  # braking onset on the run's time base [s]
    data: pd.DataFrame  # time_s and the compared signals


def prepare_run(
    run: Run,
    signals: Sequence[str] = DEFAULT_SIGNALS,
    *,
    onset_from_metadata: bool = False,
    body_cutoff_hz: float | None = BODY_CUTOFF_HZ,
) -> PreparedRun:
    """Align, filter and time a measured run (paper section 3.1)."""
    missing = [s for s in signals if s not in run.data.columns]
    if missing:
        raise ValueError(
            f"run {run.meta.run_id}: signal(s) {missing} absent; present: {run.present_signals}"
        )
    data = align_body_to_vehicle(run.data, run.meta.trigger_offset_s)
    body = [c for c in signals if c in BODY_SIGNALS]
    if body and body_cutoff_hz is not None:  # None: raw signals (the diagnosis weighs noise)
        data = lowpass(data, body, cutoff_hz=body_cutoff_hz)
    if onset_from_metadata:
        if run.meta.t_brake_s is None:
            raise ValueError(f"run {run.meta.run_id}: no t_brake_s in its metadata")
        t_b = float(run.meta.t_brake_s)
    else:
        t_b = detect_braking_onset(run.data)
    columns = ["time_s", *signals]
    return PreparedRun(
        run_id=run.meta.run_id,
        braking_level=braking_level_value(run.meta.braking_level),
        t_brake_s=t_b,
        data=data[columns].reset_index(drop=True),
    )


def with_braking_level(config: SimulationConfig, level: float, braking_s: float | None = None):
    """``config`` with another braking level (and optionally braking duration)."""
    maneuver = dataclasses.replace(config.maneuver, braking_level=level)
    if braking_s is not None:
        maneuver = dataclasses.replace(maneuver, braking_s=braking_s)
    return dataclasses.replace(config, maneuver=maneuver)
