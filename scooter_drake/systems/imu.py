"""Virtual gyroscopes on the rider's segments (paper section 3.1, Fig. 6: Opal MIMUs).

One Drake ``Gyroscope`` (C++) per segment: trunk and the right upper arm, forearm, thigh, shank.
Output: the segment's angular velocity relative to the world, expressed in the sensor frame
[rad/s]. Sensor frames, defined in the neutral pose (as the paper: "the MIMU reference frames
correspond to the neutral position of the rider"):

* x along the segment, from the distal to the proximal joint centre: trunk pelvis (hip midpoint)
  -> neck, upper arm elbow -> shoulder, forearm wrist -> elbow, thigh knee -> hip,
  shank ankle -> knee (x points up in the neutral pose).
* trunk: y medio-lateral pointing to the rider's right, z = x cross y antero-posterior (forward).
  A backward rotation of the trunk (head moving back) is a positive omega_y, as Fig. 8a.
* thigh, shank, upper arm, forearm (right side): z medio-lateral pointing laterally (to the
  right, out of the segment's lateral face, where the unit is strapped), y = z cross x
  antero-posterior (backward). The paper's Figs. 8b-c plot thigh and shank about z; its text
  calls z the medio-lateral axis for the arms. A forward rotation of the top of the segment
  (knee or pelvis moving forward) is a negative omega_z: hip extension with ankle dorsiflexion,
  the first peak of the paper's braking.

NOTE: the paper's text says y is medio-lateral for trunk, thigh and shank, but its figures plot
the sagittal (flexion-extension) motion of thigh and shank about z; in this in-plane maneuver the
thigh's and shank's rotation about an antero-posterior axis is ~0, so z = medio-lateral is the
only reading under which the paper's thigh/shank z signals exist.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import Gyroscope

from scooter_drake.models import rider_geometry as rg

# segment -> (body, distal joint centre, proximal joint centre, kind)
SEGMENTS = {
    "trunk": ("trunk", None, "neck", "trunk"),
    "upper_arm": ("right_upper_arm", "elbow", "shoulder", "limb"),
    "forearm": ("right_forearm", "wrist", "elbow", "limb"),
    "thigh": ("right_thigh", "knee", "hip", "limb"),
    "shank": ("right_shank", "ankle", "knee", "limb"),
}


def _centre(name: str | None, side: str = "right") -> np.ndarray:
    if name is None:
        return np.asarray(rg.TRUNK_ORIGIN, dtype=float)
    if name == "neck":
        return np.asarray(rg.joint_centre("neck"), dtype=float)
    return np.asarray(rg.joint_centre(name, side), dtype=float)


def sensor_rotation(segment: str) -> RotationMatrix:
    """R_BS: sensor axes in the segment's link frame (= model axes in the neutral pose)."""
    _, distal, proximal, kind = SEGMENTS[segment]
    x = _centre(proximal) - _centre(distal)
    x /= np.linalg.norm(x)
    right = np.array([0.0, -1.0, 0.0])
    lateral = right - (right @ x) * x
    lateral /= np.linalg.norm(lateral)
    if kind == "trunk":
        y = lateral
        z = np.cross(x, y)
    else:
        z = lateral
        y = np.cross(z, x)
    return RotationMatrix(np.column_stack([x, y, z]))


def add_rider_gyroscopes(builder, plant, rider_instance) -> dict:
    """Add one Gyroscope per segment; returns {segment: Gyroscope}."""
    out = {}
    for segment, (body_name, *_rest) in SEGMENTS.items():
        body = plant.GetBodyByName(body_name, rider_instance)
        X_BS = RigidTransform(sensor_rotation(segment), body.default_com())
        gyro = builder.AddSystem(Gyroscope(body, X_BS))
        gyro.set_name(f"gyro_{segment}")
        builder.Connect(plant.get_body_poses_output_port(), gyro.get_input_port(0))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), gyro.get_input_port(1))
        out[segment] = gyro
    return out
