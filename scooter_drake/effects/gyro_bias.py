"""Constant bias of the rider's gyroscopes on the three signals the paper compares.

MEMS gyros of Opal-class units drift by a few 0.01 rad/s between calibrations (in-run bias
stability is far smaller; the turn-on bias dominates a short run). One bias per compared signal:
trunk w_y, thigh w_z, shank w_z (``gyro_<segment>_<axis>_radps``); other axes are left alone
(three parameters at most). Exact: the column plus the bias. No-op on a frame without gyro
columns (the lumped rider).
"""

from scooter_drake.effects.base import Effect, EffectParameter, register

BIASED_COLUMNS = {
    "trunk_y_radps": "gyro_trunk_y_radps",
    "thigh_z_radps": "gyro_thigh_z_radps",
    "shank_z_radps": "gyro_shank_z_radps",
}


@register
class GyroBias(Effect):
    name = "gyro_bias"
    acts_before_onset = False  # changes nothing in the settled cruise
    description = "constant bias of the trunk y, thigh z and shank z gyroscopes"
    parameters = tuple(
        EffectParameter(
            name,
            "rad/s",
            -0.05,
            0.05,
            0.0,
            f"bias added to {column}",
            source="MEMS gyroscope bias, a few deg/s at most (the search bounds, +/-2.9 deg/s)",
        )
        for name, column in BIASED_COLUMNS.items()
    )
    signals = tuple(BIASED_COLUMNS.values())

    def measure(self, frame, values, config):
        active = {
            column: values[name]
            for name, column in BIASED_COLUMNS.items()
            if values[name] != 0.0 and column in frame
        }
        if not active:
            return frame
        out = frame.copy()
        for column, bias in active.items():
            out[column] = out[column] + bias
        return out
