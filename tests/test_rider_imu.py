"""Virtual gyroscopes (scooter_drake/systems/imu.py): sensor axes of the paper's MIMUs."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from scooter_drake.models import rider_geometry as rg
from scooter_drake.systems.imu import SEGMENTS, add_rider_gyroscopes, sensor_rotation


@pytest.fixture(scope="module")
def rig():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    (rider,) = Parser(plant).AddModels(str(rg.model_path("rider.sdf")))
    plant.Finalize()
    gyros = add_rider_gyroscopes(builder, plant, rider)
    diagram = builder.Build()
    return diagram, plant, gyros


def _read(rig, setup):
    diagram, plant, gyros = rig
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    setup(plant, pc)
    return {s: g.get_output_port().Eval(g.GetMyContextFromRoot(ctx)) for s, g in gyros.items()}


def test_sensor_x_along_segment_up_in_neutral_pose():
    for segment in SEGMENTS:
        R = sensor_rotation(segment).matrix()
        np.testing.assert_allclose(R[:, 0], [0, 0, 1], atol=1e-12)  # distal -> proximal
        assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(sensor_rotation("trunk").matrix()[:, 1], [0, -1, 0], atol=1e-12)
    for limb in ("upper_arm", "forearm", "thigh", "shank"):
        np.testing.assert_allclose(sensor_rotation(limb).matrix()[:, 2], [0, -1, 0], atol=1e-12)


def test_backward_pitch_of_whole_body(rig):
    """Whole rider rotating backward (about world -y, head going back) at 1 rad/s, neutral pose:
    trunk omega_y = +1 (the paper's positive trunk peak = backward rotation); thigh, shank, arms
    omega_z = +1 (their top moving back; forward = negative z, the paper's first leg peak)."""

    def setup(plant, pc):
        trunk = plant.GetBodyByName("trunk")
        from pydrake.multibody.math import SpatialVelocity

        plant.SetFreeBodySpatialVelocity(pc, trunk, SpatialVelocity([0, -1.0, 0], [0, 0, 0]))

    w = _read(rig, setup)
    np.testing.assert_allclose(w["trunk"], [0, 1, 0], atol=1e-12)
    for limb in ("upper_arm", "forearm", "thigh", "shank"):
        np.testing.assert_allclose(w[limb], [0, 0, 1], atol=1e-12)


def test_joint_rotations_map_to_expected_axes(rig):
    """Knee extension rate (+) swings the shank's distal end forward (rotation about -y world,
    the top of the shank going back relative to its ankle end) -> shank omega_z = +rate.
    Hip rotation about the long axis shows on x. A 90 deg hip flexion puts the thigh's x forward,
    and the gyro still reads in the segment frame."""

    def setup(plant, pc):
        plant.GetJointByName("right_knee_flexion").set_angular_rate(pc, 0.7)
        plant.GetJointByName("right_hip_rotation").set_angular_rate(pc, 0.3)

    w = _read(rig, setup)
    # knee axis (right) is -y: knee rate +0.7 -> shank omega = 0.7 * (-y) world = +0.7 on z_S (-y)
    # plus the hip rotation about -z (long axis) -> -0.3 on x
    np.testing.assert_allclose(w["shank"], [-0.3, 0, 0.7], atol=1e-12)
    np.testing.assert_allclose(w["thigh"], [-0.3, 0, 0], atol=1e-12)
    np.testing.assert_allclose(w["trunk"], [0, 0, 0], atol=1e-12)

    def flexed(plant, pc):
        plant.GetJointByName("right_hip_flexion").set_angle(pc, np.pi / 2)
        plant.GetJointByName("right_hip_flexion").set_angular_rate(pc, 0.5)

    w = _read(rig, flexed)
    np.testing.assert_allclose(w["thigh"], [0, 0, 0.5], atol=1e-12)
