"""Rider model (sdf/rider.sdf): structure, mass, DoFs and reference-posture kinematics."""

import math
import pathlib

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    DiscreteContactApproximation,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import scooter_drake
from scooter_drake.models import rider_geometry as rg
from scooter_drake.models import rider_sdf

SDF = pathlib.Path(scooter_drake.__file__).resolve().parent.parent / "sdf" / "rider.sdf"

# Table 4, written out again (independent of rider_geometry): (kind, dims) per body, x2 if sided
TABLE4 = [
    ("box", (0.28, 0.23, 0.07), 2),  # foot
    ("ell", (0.01, 0.01, 0.01), 2),  # ankle
    ("ell", (0.059, 0.059, 0.195), 2),  # lower leg
    ("ell", (0.06, 0.06, 0.06), 2),  # knee
    ("ell", (0.088, 0.088, 0.23), 2),  # upper leg
    ("ell", (0.093, 0.093, 0.125), 1),  # head
    ("cyl", (0.03, 0.05), 1),  # neck
    ("ell", (0.158, 0.158, 0.33), 1),  # core
    ("ell", (0.065, 0.170, 0.36), 1),  # chest
    ("ell", (0.1, 0.15, 0.33), 1),  # pelvis
    ("ell", (0.041, 0.041, 0.150), 2),  # arm
    ("ell", (0.04, 0.04, 0.04), 2),  # elbow
    ("ell", (0.045, 0.045, 0.130), 2),  # forearm
    ("ell", (0.02, 0.02, 0.02), 2),  # wrist
    ("box", (0.1, 0.09, 0.018), 2),  # hand
]

PAPER_JOINTS = {  # joint of section 2.2 -> number of DoF
    "neck": 3,
    "right_shoulder": 3,
    "left_shoulder": 3,
    "right_hip": 3,
    "left_hip": 3,
    "right_ankle": 3,
    "left_ankle": 3,
    "right_elbow": 2,
    "left_elbow": 2,
    "right_wrist": 2,
    "left_wrist": 2,
    "right_knee": 1,
    "left_knee": 1,
}
PAPER_BODIES = ["trunk", "head"] + [
    f"{s}_{b}"
    for s in ("right", "left")
    for b in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
]


def make_plant(time_step=0.0, sap=False):
    plant = MultibodyPlant(time_step)
    if sap:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    (model,) = Parser(plant).AddModels(str(SDF))
    plant.Finalize()
    return plant, model


@pytest.fixture(scope="module")
def plant():
    return make_plant()[0]


def test_model_path_finds_files():
    assert rg.model_path("rider.sdf").resolve() == SDF
    assert rg.model_path("rider_params.yaml").is_file()


def test_generated_file_is_up_to_date():
    assert SDF.read_text() == rider_sdf.generate()


@pytest.mark.parametrize("time_step,sap", [(0.0, False), (0.002, False), (0.002, True)])
def test_parses_and_finalizes(time_step, sap):
    plant, _ = make_plant(time_step, sap)
    assert plant.num_velocities() == 37


def test_sap_discrete_plant_steps():
    builder = DiagramBuilder()

    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="sap"), builder
    )
    Parser(plant).AddModels(str(SDF))
    plant.Finalize()
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = plant.GetMyContextFromRoot(sim.get_mutable_context())
    plant.get_actuation_input_port().FixValue(ctx, np.zeros(plant.num_actuators()))
    sim.AdvanceTo(0.02)  # free fall, no contact partner: just check it steps
    assert np.all(np.isfinite(plant.GetPositions(ctx)))


def test_total_mass_independent_of_generator(plant):
    ctx = plant.CreateDefaultContext()
    rider = plant.GetModelInstanceByName("rider")
    mass = sum(plant.get_body(b).get_mass(ctx) for b in plant.GetBodyIndices(rider))
    assert mass == pytest.approx(76.0, abs=0.5)
    vol = 0.0
    for kind, d, n in TABLE4:
        if kind == "ell":
            v = 4 / 3 * math.pi * d[0] * d[1] * d[2]
        elif kind == "box":
            v = d[0] * d[1] * d[2]
        else:
            v = math.pi * d[0] ** 2 * d[1]
        vol += n * v
    rho = rg.density()
    assert rho * vol == pytest.approx(76.0, abs=0.5)
    assert rho == pytest.approx(76.0 / vol, rel=1e-9)
    assert 930.0 * vol == pytest.approx(105.3, abs=0.2)  # the paper's density -> 105 kg


def test_bodies_and_masses(plant):
    ctx = plant.CreateDefaultContext()
    massive = [
        plant.get_body(b)
        for b in plant.GetBodyIndices(plant.GetModelInstanceByName("rider"))
        if plant.get_body(b).get_mass(ctx) > 0
    ]
    assert sorted(b.name() for b in massive) == sorted(PAPER_BODIES)
    assert plant.GetBodyByName("trunk").is_floating_base_body()
    m = {b.name(): b.get_mass(ctx) for b in massive}
    assert m["right_thigh"] == pytest.approx(m["left_thigh"])
    assert m["trunk"] == pytest.approx(48.25, abs=0.05)


def test_dof_count_and_joints(plant):
    assert plant.num_velocities() == 37
    assert plant.num_positions() == 38  # quaternion floating base
    assert plant.num_actuators() == 31
    names = rg.dof_names()
    assert len(names) == 31 == len(set(names))
    per_joint = {}
    for name in names:
        j = plant.GetJointByName(name)
        assert isinstance(j, RevoluteJoint)
        assert j.num_velocities() == 1
        owner = next(s.name for s in rg.JOINTS if name in [d.name for d in s.dofs])
        per_joint[owner] = per_joint.get(owner, 0) + 1
    assert per_joint == PAPER_JOINTS
    print("DoF breakdown: floating base 6 +", per_joint, "=", 6 + sum(per_joint.values()))


def test_joint_axes_mirror(plant):
    for spec in rg.JOINTS:
        if not spec.name.startswith("right"):
            continue
        for d in spec.dofs:
            a_r = np.array(d.axis)
            a_l = np.array(
                next(
                    x.axis
                    for s in rg.JOINTS
                    for x in s.dofs
                    if x.name == d.name.replace("right", "left")
                )
            )
            # mirror about the sagittal plane: y component kept, x and z flipped
            assert np.allclose(a_l, a_r * np.array([-1, 1, -1]))


def test_straight_leg_height(plant):
    """Zero posture: sole-to-hip height = Table 4 distances (hand computation)."""
    ctx = plant.CreateDefaultContext()
    hip = plant.GetFrameByName("right_thigh")  # origin = hip centre
    sole = plant.GetFrameByName("right_sole")
    p = hip.CalcPoseInWorld(ctx).translation() - sole.CalcPoseInWorld(ctx).translation()
    expected = (0.92 - 0.46) + (0.46 - 0.07) + (0.07 - (0.02 - 0.07 / 2))
    assert p[2] == pytest.approx(expected, abs=1e-9)
    assert p[0] == pytest.approx(-0.23 + 0.20)


def test_leg_chain_reference_posture_by_hand(plant):
    """Planar hand computation of the hip height above the sole in the Table 5 posture."""
    post = rg.reference_posture()
    ctx = plant.CreateDefaultContext()
    rg.set_posture(plant, ctx, post)
    X_WS = plant.GetFrameByName("right_sole").CalcPoseInWorld(ctx)
    p_SH = X_WS.inverse().multiply(
        plant.GetFrameByName("right_thigh").CalcPoseInWorld(ctx).translation()
    )
    a, k = math.radians(0.6), math.radians(-1.0)
    # foot flat; shank tilts forward by the dorsiflexion a, thigh by a + ... (q about -y)
    t_sh = a  # shank top forward by a (foot rel. shank = +a toe up)
    t_th = a + k  # knee: shank rel. thigh = k
    ankle = np.array([-0.23 + 0.20, 0.07 - rg.SOLE_Z])
    knee = ankle + 0.39 * np.array([math.sin(t_sh), math.cos(t_sh)])
    hip = knee + 0.46 * np.array([math.sin(t_th), math.cos(t_th)])
    assert p_SH[[0, 2]] == pytest.approx(hip, abs=1e-9)


def test_grips_in_reference_posture(plant):
    g = rg.grip_points_in_rider_frame(plant=plant)
    right, left = g["right"], g["left"]
    # reported place (docs/rider-model.md): 0.429 m ahead of the soles' midpoint,
    # +-0.174 m lateral, 0.995 m above the soles
    assert right == pytest.approx([0.429, -0.174, 0.995], abs=2e-3)
    assert left == pytest.approx(right * np.array([1, -1, 1]), abs=1e-9)
    # Xiaomi Pro 2 handlebar about 0.97 m above the deck: within 5 cm
    assert abs(right[2] - 0.97) < 0.05
    # forward of the hips and of the feet
    hip_x = 0.5 * (-0.23 + -0.23) - (-0.20)
    assert right[0] > hip_x + 0.3
    # the hand-handlebar revolute axes line up with the lateral axis (closed loop possible)
    for side in ("right", "left"):
        axis = g[f"bar_axis_{side}"]
        assert math.degrees(math.acos(min(1.0, axis[1]))) < 1.5


def test_params_cover_every_dof():
    params = rg.load_rider_params()
    assert set(params.gains) == set(rg.dof_names(lumbar=True))
    assert params.gains["right_shoulder_abduction"].kp == pytest.approx(21.274)
    assert params.gains["left_knee_flexion"].kd == pytest.approx(0.006)
    assert params.grip_angle_deg == pytest.approx(16.7)
    post = rg.reference_posture(params)
    assert math.degrees(post["left_shoulder_rotation"]) == pytest.approx(-29.6)
    assert math.degrees(post["right_elbow_rotation"]) == pytest.approx(61.3)
    assert all(g.kp > 0 and g.kd > 0 for g in params.gains.values())


def test_foot_collision_geometry():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.002), builder)
    Parser(plant).AddModels(str(SDF))
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    sg_ctx = scene_graph.GetMyContextFromRoot(ctx)
    query = scene_graph.get_query_output_port().Eval(sg_ctx)
    inspector = query.inspector()
    ids = inspector.GetAllGeometryIds()
    names = sorted(
        inspector.GetName(g) for g in ids if inspector.GetProximityProperties(g) is not None
    )
    corners = [
        f"{s}_foot_sole_{x}_{y}_sphere"
        for s in ("left", "right")
        for x in ("heel", "toe")
        for y in ("lateral", "medial")
    ]
    assert names == sorted(
        [f"rider::{n}" for n in corners]
        + ["rider::left_foot_sole_box", "rider::right_foot_sole_box"]
    )
    # the two foot boxes overlap by 3 cm at y = 0 (0.23 m wide feet at +-0.1 m): filtered
    assert query.ComputePointPairPenetration() == []
    # sphere bottoms lie on the sole plane
    plant_ctx = plant.GetMyContextFromRoot(ctx)
    X_WS = plant.GetFrameByName("right_sole").CalcPoseInWorld(plant_ctx)
    for g in ids:
        if "right_foot_sole_" in inspector.GetName(g) and "sphere" in inspector.GetName(g):
            p_WG = query.GetPoseInWorld(g).translation()
            p_SG = X_WS.inverse().multiply(p_WG)
            assert p_SG[2] == pytest.approx(rider_sdf.CONTACT_SPHERE_RADIUS)
