"""AHRS pitch misalignment: the deck accelerometer's axes rotated about y against the deck's.

A unit strapped or glued to the deck sits a few tenths of a degree to a few degrees off the deck
plane; the paper's a_x is then a mix of the deck's x and z specific forces. With the sensor
frame S the deck frame rotated by delta about +y (nose-down positive, as the deck pitch),
R_DS = R_y(delta), the reading is f_S = R_DS^T f_D:

    ax_S = cos(delta) ax_D - sin(delta) az_D,    az_S = sin(delta) ax_D + cos(delta) az_D.

At rest on level ground az_D = g, so ax_S = -g sin(delta): a misaligned unit reads as a deck
pitched by delta. The DataFrame has only the deck x specific force; when ``az_deck_mps2`` is
missing, az_D is taken as g cos(pitch) + a sin(pitch) (a = d speed / dt), i.e. the deck's vertical
acceleration (a few 0.1 m/s^2 at brake onset) is neglected: an error below sin(delta) x that,
0.02 m/s^2 at delta = 0.05 rad. The exact transform needs the accelerometer's z axis as a column
(the Drake Accelerometer outputs it; ``simulate.to_dataframe`` logs only x).
"""

import math

import numpy as np

from scooter_drake.effects.base import Effect, EffectParameter, register


def deck_z_specific_force(frame, g_mps2: float) -> np.ndarray:
    """az_deck_mps2 when the frame has it, else the quasi-static estimate (module docstring)."""
    if "az_deck_mps2" in frame:
        return frame["az_deck_mps2"].to_numpy()
    pitch = frame["pitch_deck_rad"].to_numpy()
    time = frame["time_s"].to_numpy()
    speed = frame["speed_mps"].to_numpy()
    accel = np.gradient(speed, time) if len(time) > 1 else np.zeros_like(speed)
    return g_mps2 * np.cos(pitch) + accel * np.sin(pitch)


@register
class ImuMisalignment(Effect):
    name = "imu_misalignment"
    acts_before_onset = False  # changes nothing in the settled cruise
    description = "AHRS pitch misalignment: the accelerometer's x axis tilted against the deck"
    parameters = (
        EffectParameter(
            "pitch_rad",
            "rad",
            -0.1,
            0.1,
            0.0,
            "sensor pitch about deck y, + = nose down",
            plausible=(-0.05, 0.05),
            source="a logger mounted on the deck by hand: within about 3 degrees",
        ),
    )
    signals = ("ax_deck_mps2",)

    def measure(self, frame, values, config):
        delta = values["pitch_rad"]
        if delta == 0.0:
            return frame
        out = frame.copy()
        ax = out["ax_deck_mps2"].to_numpy()
        az = deck_z_specific_force(out, config.gravity_mps2)
        c, s = math.cos(delta), math.sin(delta)
        out["ax_deck_mps2"] = c * ax - s * az
        if "az_deck_mps2" in out:
            out["az_deck_mps2"] = s * ax + c * az
        return out
