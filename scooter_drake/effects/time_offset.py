"""Clock offset between the vehicle and the body acquisition systems.

The paper's two systems (AHRS and tachometers on the vehicle, Opal units on the rider) are
started by a trigger; the run format calls the residual offset ``trigger_offset_s`` with
t_body = t_vehicle + offset (docs/run-format.md, ``runs.processing.align_body_to_vehicle``): the
body sample stamped t happened at vehicle time t - offset. So the measured gyro column at stamp
t holds the true signal at t - offset (offset > 0: the body signals appear late):

    gyro_measured(t) = gyro(t - offset),

linear interpolation on the frame's time grid, the end values held where t - offset leaves the
record (no NaN). ``align_body_to_vehicle(frame, offset)`` undoes it (up to the interpolation and
the held ends). Only the ``gyro_*`` columns move; no-op without them.
"""

import numpy as np

from scooter_drake.effects.base import Effect, EffectParameter, register


def body_columns(frame) -> list[str]:
    return [column for column in frame.columns if column.startswith("gyro_")]


@register
class TimeOffset(Effect):
    name = "time_offset"
    acts_before_onset = False  # changes nothing in the settled cruise
    description = "clock offset of the body (gyro) acquisition system against the vehicle's"
    parameters = (
        EffectParameter(
            "offset_s",
            "s",
            -0.1,
            0.1,
            0.0,
            "t_body - t_vehicle, + = gyro signals appear late",
            plausible=(-0.05, 0.05),
            source="two acquisition systems triggered by one pulse: latencies of 5-30 ms",
        ),
    )
    signals = ("gyro_trunk_y_radps", "gyro_thigh_z_radps", "gyro_shank_z_radps")

    def measure(self, frame, values, config):
        offset = values["offset_s"]
        columns = body_columns(frame)
        if offset == 0.0 or not columns:
            return frame
        out = frame.copy()
        time = out["time_s"].to_numpy()
        for column in columns:
            out[column] = np.interp(time - offset, time, out[column].to_numpy())
        return out
