"""The rider variant with a lumbar joint (sdf/rider_lumbar.sdf) and the lumbar_compliance effect.

Expected values: the Table 4 pelvis ellipsoid's volume at the rider's density (hand formula),
mass conservation (splitting a body moves no mass), unchanged kinematics at a straight lumbar
joint, the effect's gain formula kp = 1/c, kd = 2 zeta sqrt(kp I), and the rigid limit (a very
stiff lumbar joint moves like the one-piece trunk).
"""

import math

import numpy as np
import pytest

from scooter_drake.config import SimulationConfig, resolve_model_path
from scooter_drake.diagram import MakeScooterDiagram
from scooter_drake.effects import default_candidates
from scooter_drake.effects.lumbar_compliance import (
    LUMBAR_RIDER_SDF,
    UPPER_BODY_INERTIA_KGM2,
    LumbarCompliance,
)
from scooter_drake.models import rider_geometry as rg
from scooter_drake.models import rider_sdf
from scooter_drake.simulate import simulate

RIGID_SDF = resolve_model_path("package://scooter_drake/rider.sdf")
LUMBAR_SDF = resolve_model_path(LUMBAR_RIDER_SDF)


@pytest.fixture(scope="module")
def plants():
    return rg._build_plant(RIGID_SDF), rg._build_plant(LUMBAR_SDF)


def test_generated_file_is_up_to_date():
    assert LUMBAR_SDF.read_text() == rider_sdf.generate(lumbar=True)
    assert RIGID_SDF.read_text() == rider_sdf.generate(lumbar=False)


def test_split_moves_no_mass_and_the_pelvis_is_the_table4_ellipsoid(plants):
    rigid, lumbar = plants
    total = 76.0  # the rider's mass, both variants (rider_geometry.TOTAL_MASS_KG)
    assert rigid.CalcTotalMass(rigid.CreateDefaultContext()) == pytest.approx(total, rel=1e-5)
    assert lumbar.CalcTotalMass(lumbar.CreateDefaultContext()) == pytest.approx(total, rel=1e-5)
    rho = rg.density()
    pelvis = 4.0 / 3.0 * math.pi * 0.1 * 0.15 * 0.33 * rho  # Table 4 pelvis semi-axes
    assert lumbar.GetBodyByName("pelvis").default_mass() == pytest.approx(pelvis, rel=1e-5)
    assert lumbar.GetBodyByName("trunk").default_mass() + pelvis == pytest.approx(
        rigid.GetBodyByName("trunk").default_mass(), rel=1e-5
    )
    joint = lumbar.GetJointByName("lumbar_flexion")
    assert joint.parent_body().name() == "trunk" and joint.child_body().name() == "pelvis"
    for side in ("right", "left"):  # the hips hang from the pelvis now
        hip = lumbar.GetJointByName(f"{side}_hip_flexion")
        assert hip.parent_body().name() == "pelvis"
    ctx = lumbar.CreateDefaultContext()
    centre = joint.frame_on_child().CalcPoseInWorld(ctx).translation()
    np.testing.assert_allclose(centre, rg.LUMBAR_CENTRE, atol=1e-9)


def test_straight_lumbar_joint_keeps_the_table5_kinematics(plants):
    """At lumbar_flexion 0 every grip and sole, and the whole-body CoM, is where the rigid rider
    has it (relative to the trunk, the floating base of both)."""
    rigid, lumbar = plants
    out = []
    for plant, lumbar_on in ((rigid, False), (lumbar, True)):
        ctx = plant.CreateDefaultContext()
        rg.set_posture(plant, ctx, rg.reference_posture(lumbar=lumbar_on))
        X_TW = plant.GetBodyByName("trunk").EvalPoseInWorld(ctx).inverse()
        points = [
            plant.GetFrameByName(f).CalcPoseInWorld(ctx).translation()
            for f in ("right_grip", "left_grip", "right_sole", "left_sole")
        ]
        points.append(plant.CalcCenterOfMassPositionInWorld(ctx))
        out.append(np.array([X_TW.multiply(p) for p in points]))
    # within 1 um: the SDF files print inertial data to 6 significant digits
    np.testing.assert_allclose(out[1], out[0], atol=1e-6)


def test_upper_body_inertia_constant_matches_the_model(plants):
    """UPPER_BODY_INERTIA_KGM2 (used in the effect's damping ratio) = trunk, head and arms about
    the lumbar axis at the Table 5 posture, summed body by body with the parallel-axis theorem."""
    _, plant = plants
    ctx = plant.CreateDefaultContext()
    rg.set_posture(plant, ctx, rg.reference_posture(lumbar=True))
    lower = ("pelvis", "thigh", "shank", "foot")
    centre = np.asarray(rg.LUMBAR_CENTRE)
    inertia = 0.0
    for index in plant.GetBodyIndices(plant.GetModelInstanceByName("rider")):
        body = plant.get_body(index)
        if body.default_mass() == 0 or any(body.name().endswith(k) for k in lower):
            continue
        X_WB = body.EvalPoseInWorld(ctx)
        M = body.CalcSpatialInertiaInBodyFrame(ctx)
        com = X_WB.multiply(M.get_com())
        I_com = M.Shift(M.get_com()).CalcRotationalInertia().ReExpress(X_WB.rotation())
        r = com - centre
        inertia += I_com.CopyToFullMatrix3()[1, 1] + M.get_mass() * (r[0] ** 2 + r[2] ** 2)
    assert inertia == pytest.approx(UPPER_BODY_INERTIA_KGM2, rel=0.005)


def test_effect_gains_and_neutral():
    effect = LumbarCompliance()
    kp, kd = effect.gains({"compliance_rad_per_Nm": 0.01, "damping_ratio": 0.5})
    assert kp == pytest.approx(100.0)
    assert kd == pytest.approx(2 * 0.5 * math.sqrt(100.0 * 4.94))  # 22.23 N m s/rad
    config = SimulationConfig()
    config.model.rider = "anatomical"
    assert effect.configure(config, LumbarCompliance.defaults()) is config  # rigid: nothing
    swapped = effect.configure(config, {"compliance_rad_per_Nm": 0.01, "damping_ratio": 0.5})
    assert swapped.model.rider_sdf == LUMBAR_RIDER_SDF
    assert swapped.model.rider_gains["lumbar_flexion"] == pytest.approx([kp, kd])
    assert config.model.rider_sdf.endswith("/rider.sdf")  # the caller's config is not touched
    assert "lumbar_compliance" not in default_candidates()  # offered only when named


def test_effect_needs_the_anatomical_rider():
    config = SimulationConfig()  # lumped rider
    with pytest.raises(ValueError, match="compliance_rad_per_Nm = 0.01.*anatomical"):
        LumbarCompliance().configure(config, {"compliance_rad_per_Nm": 0.01, "damping_ratio": 1})


def test_lumbar_gains_on_the_rigid_rider_are_an_error():
    config = SimulationConfig()
    config.model.rider = "anatomical"
    config.model.rider_gains["lumbar_flexion"] = [100.0, 10.0]
    with pytest.raises(ValueError, match=r"rider_gains\.lumbar_flexion.*no joint"):
        MakeScooterDiagram(config)


def test_lumbar_gains_reach_the_pd_actuator():
    config = SimulationConfig()
    config.model.rider = "anatomical"
    config.effects["lumbar_compliance"] = {"compliance_rad_per_Nm": 0.02, "damping_ratio": 0.3}
    built = MakeScooterDiagram(config)
    plant = built.plant
    joint = plant.GetJointByName("lumbar_flexion")
    (actuator,) = [
        plant.get_joint_actuator(i)
        for i in plant.GetJointActuatorIndices(built.systems["rider"].instance)
        if plant.get_joint_actuator(i).joint().index() == joint.index()
    ]
    gains = actuator.get_controller_gains()
    assert gains.p == pytest.approx(50.0)  # 1 / 0.02, no extra posture stiffness on it
    assert gains.d == pytest.approx(2 * 0.3 * math.sqrt(50.0 * 4.94))


def test_the_neuromuscular_delay_leaves_the_lumbar_joint_instantaneous(plants):
    """The reflex delay acts on the Table 6 gains only; the lumbar gain is a lumped compliance
    (like the extra posture stiffness) and must not be delayed: delaying the whole lumbar
    stiffness made the rider fall over during cruise (kp 200 N m/rad, 37.5 ms)."""
    from scooter_drake.effects.neuromuscular_delay import reflex_gains

    _, lumbar = plants
    config = SimulationConfig()
    config.model.rider_gains["lumbar_flexion"] = [200.0, 44.0]
    instance = lumbar.GetJointByName("lumbar_flexion").model_instance()
    names, kp, kd = reflex_gains(lumbar, instance, config)
    gains = dict(zip(names, zip(kp, kd, strict=True), strict=True))
    assert gains["lumbar_flexion"] == (0.0, 0.0)
    for dof, (kp_table, kd_table) in config.model.rider_gains.items():
        if dof != "lumbar_flexion":  # the Table 6 gains, both sides
            assert gains[f"right_{dof}"] == pytest.approx((kp_table, kd_table))
            assert gains[f"left_{dof}"] == pytest.approx((kp_table, kd_table))


def short_maneuver(effects=None) -> SimulationConfig:
    config = SimulationConfig()
    m = config.maneuver
    m.standstill_s, m.throttle_ramp_s, m.acceleration_s, m.braking_s = 0.5, 2.0, 4.0, 0.8
    m.braking_level = 1.0
    config.model.rider = "anatomical"
    config.effects = dict(effects or {})
    return config


def test_a_very_stiff_lumbar_joint_moves_like_the_rigid_trunk():
    """Rigid limit: lumbar kp 1e5 N m/rad (upper body alone at 23 Hz) against the one-piece trunk,
    heavy braking: the trunk gyro differs by < 3 % of its peak."""
    rigid = simulate(short_maneuver())
    stiff = simulate(
        short_maneuver({"lumbar_compliance": {"compliance_rad_per_Nm": 1e-5, "damping_ratio": 0.7}})
    )
    t_b = short_maneuver().maneuver.t_brake_s
    after = rigid.time_s >= t_b
    w_rigid = rigid.loc[after, "gyro_trunk_y_radps"].to_numpy()
    w_stiff = stiff.loc[stiff.time_s >= t_b, "gyro_trunk_y_radps"].to_numpy()
    peak = np.max(np.abs(w_rigid))
    assert peak > 0.05  # braking moves the trunk at all
    assert np.max(np.abs(w_stiff - w_rigid)) < 0.03 * peak
