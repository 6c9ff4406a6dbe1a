"""Per-DoF posture stiffness and damping of the anatomical rider (config -> PD gains).

Expected values are Table 6 of the paper (sdf/rider_params.yaml, typed here as literals) plus the
configured extra stiffness k and damping k x time scale, checked on the PD gains SAP applies.
"""

import pytest
from pydrake.multibody.tree import JointActuatorIndex

from scooter_drake.config import SimulationConfig, dump_config, load_config, validate
from scooter_drake.diagram import MakeScooterDiagram

# Table 6 (kp N m/rad, kd N m s/rad) and a default DoF (2 Hz, zeta 0.7): sdf/rider_params.yaml.
HIP = (1.088, 0.031)
KNEE = (19.278, 0.006)
ANKLE = (2.161, 0.028)
SHOULDER_FLEXION = (1.633, 0.013)
NECK_FLEXION = (9.8, 1.1)


def actuator_gains(config) -> dict:
    built = MakeScooterDiagram(config)
    plant = built.plant
    rider = built.systems["rider"].instance
    out = {}
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.model_instance() == rider:
            gains = actuator.get_controller_gains()
            out[actuator.joint().name()] = (gains.p, gains.d)
    return out


def anatomical() -> SimulationConfig:
    config = SimulationConfig()
    config.model.rider = "anatomical"
    return config


@pytest.fixture(scope="module")
def default_gains():
    return actuator_gains(anatomical())


def test_default_gains_are_table6_plus_group_stiffness(default_gains):
    # defaults: legs +200 N m/rad, arms +250 N m/rad, damping time 0.015 s, no per-DoF entries
    for side in ("right", "left"):
        assert default_gains[f"{side}_hip_flexion"] == pytest.approx(
            (HIP[0] + 200.0, HIP[1] + 200.0 * 0.015)
        )
        assert default_gains[f"{side}_shoulder_flexion"] == pytest.approx(
            (SHOULDER_FLEXION[0] + 250.0, SHOULDER_FLEXION[1] + 250.0 * 0.015)
        )
    assert default_gains["neck_flexion"] == pytest.approx(NECK_FLEXION)


def test_per_dof_entries_override_the_group_values(default_gains):
    config = anatomical()
    config.model.rider_extra_stiffness_by_joint_Nm_per_rad = {
        "hip_flexion": 123.0,
        "knee_flexion": 0.0,  # 0 removes the group's extra stiffness: Table 6 only
        "neck_flexion": 50.0,  # a DoF outside the groups
    }
    config.model.rider_extra_damping_by_joint_s = {"hip_flexion": 0.02}
    validate(config)
    gains = actuator_gains(config)
    for side in ("right", "left"):
        assert gains[f"{side}_hip_flexion"] == pytest.approx((HIP[0] + 123.0, HIP[1] + 2.46))
        assert gains[f"{side}_knee_flexion"] == pytest.approx(KNEE)
        # untouched DoFs keep the group value and the common damping time
        assert gains[f"{side}_ankle_flexion"] == pytest.approx((ANKLE[0] + 200.0, ANKLE[1] + 3.0))
    assert gains["neck_flexion"] == pytest.approx((NECK_FLEXION[0] + 50.0, NECK_FLEXION[1] + 0.75))
    changed = {"hip_flexion", "knee_flexion", "neck_flexion"}
    for name, value in gains.items():
        if name.removeprefix("right_").removeprefix("left_") not in changed:
            assert value == default_gains[name], name


def test_per_dof_entries_are_validated():
    config = anatomical()
    config.model.rider_extra_stiffness_by_joint_Nm_per_rad = {"spine_twist": 10.0}
    with pytest.raises(ValueError, match="unknown DoF 'spine_twist'"):
        validate(config)
    # a DoF of the lumbar variant only (sdf/rider_lumbar.sdf), given for the rigid rider.sdf
    config.model.rider_extra_stiffness_by_joint_Nm_per_rad = {"lumbar_flexion": 10.0}
    with pytest.raises(ValueError, match="lumbar_flexion = 10.0.*has no joint"):
        MakeScooterDiagram(config)
    config = anatomical()
    config.model.rider_extra_damping_by_joint_s = {"knee_flexion": -0.01}
    with pytest.raises(ValueError, match="knee_flexion"):
        validate(config)


def test_per_dof_entries_round_trip_through_yaml(tmp_path):
    config = anatomical()
    config.model.rider_extra_stiffness_by_joint_Nm_per_rad = {"hip_flexion": 120.5}
    config.model.rider_extra_damping_by_joint_s = {"knee_flexion": 0.02}
    path = tmp_path / "config.yaml"
    path.write_text(dump_config(config))
    loaded = load_config(path)
    assert loaded.model.rider_extra_stiffness_by_joint_Nm_per_rad == {"hip_flexion": 120.5}
    assert loaded.model.rider_extra_damping_by_joint_s == {"knee_flexion": 0.02}
    assert SimulationConfig().model.rider_extra_stiffness_by_joint_Nm_per_rad == {}
