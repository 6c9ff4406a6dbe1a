"""Rider joint torques T = S + D (scooter_drake/systems/joint_control.py): hand calculations."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector  # noqa: F401  (API used by the system)

from scooter_drake.models import rider_geometry as rg
from scooter_drake.systems.joint_control import RiderJointController

G = 9.81


@pytest.fixture(scope="module")
def setup():
    plant = MultibodyPlant(0.0)
    (rider,) = Parser(plant).AddModels(str(rg.model_path("rider.sdf")))
    plant.Finalize()
    q0 = rg.reference_posture()
    gains = {name: (1.0 + i, 0.1 * (i + 1)) for i, name in enumerate(q0)}
    ctrl = RiderJointController(plant, rider, q0, gains, gravity_mps2=G)
    return plant, rider, q0, gains, ctrl


def _context(plant, posture):
    """Rider in ``posture`` with the right sole flat on the ground (sole frame = world axes)."""
    ctx = plant.CreateDefaultContext()
    rg.set_posture(plant, ctx, posture)
    trunk = plant.GetBodyByName("trunk")
    X_WS = plant.GetFrameByName("right_sole").CalcPoseInWorld(ctx)
    plant.SetFreeBodyPose(ctx, trunk, X_WS.inverse().multiply(trunk.EvalPoseInWorld(ctx)))
    return ctx


def _hand_ankle_torque(plant, ctx, side, ctrl):
    """Foot moment balance about the ankle: S = -a . [(c - o) x F + (p_foot - o) x m_f g]."""
    foot = plant.GetBodyByName(f"{side}_foot")
    joint = plant.GetJointByName(f"{side}_ankle_flexion")
    X_WJ = joint.frame_on_child().CalcPoseInWorld(ctx)
    o = X_WJ.translation()
    a = X_WJ.rotation().multiply(joint.revolute_axis())
    mass = plant.CalcTotalMass(ctx)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    soles = {
        s: plant.GetFrameByName(f"{s}_sole").CalcPoseInWorld(ctx).translation()
        for s in ("right", "left")
    }
    shift = com - 0.5 * (soles["right"] + soles["left"])
    shift[2] = 0
    c = soles[side] + shift
    F = np.array([0, 0, 0.5 * mass * G])
    p_f = foot.CalcCenterOfMassInBodyFrame(ctx)
    p_f = foot.EvalPoseInWorld(ctx).multiply(p_f)
    w_f = np.array([0, 0, -foot.get_mass(ctx) * G])
    return -a @ (np.cross(c - o, F) + np.cross(p_f - o, w_f))


def test_static_ankle_matches_hand_calculation(setup):
    plant, rider, q0, gains, ctrl = setup
    ctx = _context(plant, q0)
    S = dict(zip(ctrl.joint_names, ctrl.static_torques(ctx), strict=True))
    for side in ("right", "left"):
        assert S[f"{side}_ankle_flexion"] == pytest.approx(
            _hand_ankle_torque(plant, ctx, side, ctrl), abs=1e-9
        )
    # Table 5 posture: CoM 1.4 cm ahead of the ankles -> plantarflexing torque (calf), ~ -4.3 N m
    assert -6.0 < S["right_ankle_flexion"] < -3.0
    assert S["right_ankle_flexion"] == pytest.approx(S["left_ankle_flexion"], abs=1e-9)


def test_static_depends_on_configuration_with_the_right_sign(setup):
    plant, rider, q0, gains, ctrl = setup
    base = dict(zip(ctrl.joint_names, ctrl.static_torques(_context(plant, q0)), strict=True))
    lean = dict(q0)
    for side in ("right", "left"):
        lean[f"{side}_ankle_flexion"] += np.radians(5.0)  # whole body leans forward over the feet
    ctx = _context(plant, lean)
    S = dict(zip(ctrl.joint_names, ctrl.static_torques(ctx), strict=True))
    # More forward lean -> more plantarflexing torque, by ~ (m - m_feet) g l sin(5 deg) / 2
    assert S["right_ankle_flexion"] < base["right_ankle_flexion"] - 20.0
    assert S["right_ankle_flexion"] == pytest.approx(
        _hand_ankle_torque(plant, ctx, "right", ctrl), abs=1e-9
    )
    # Arms: shoulder flexed forward 31.8 deg -> flexing torque holds them against gravity.
    sh = base["right_shoulder_flexion"]
    assert sh > 0
    up = plant.GetBodyByName("right_upper_arm")
    ctx0 = _context(plant, q0)
    joint = plant.GetJointByName("right_shoulder_flexion")
    X_WJ = joint.frame_on_child().CalcPoseInWorld(ctx0)
    a = X_WJ.rotation().multiply(joint.revolute_axis())
    moment = np.zeros(3)
    for name in ("right_upper_arm", "right_forearm", "right_hand"):
        body = plant.GetBodyByName(name)
        p = body.EvalPoseInWorld(ctx0).multiply(body.CalcCenterOfMassInBodyFrame(ctx0))
        moment += np.cross(p - X_WJ.translation(), [0, 0, -body.get_mass(ctx0) * G])
    assert sh == pytest.approx(-a @ moment, rel=1e-9)
    del up


def test_static_balances_the_free_body(setup):
    """S plus the modelled foot forces is a static equilibrium: generalized accelerations at
    rest with the support applied vanish."""
    plant, rider, q0, gains, ctrl = setup
    ctx = _context(plant, q0)
    S = ctrl.static_torques(ctx)
    tau = plant.CalcGravityGeneralizedForces(ctx)
    tau[ctrl._v_index] += S
    # floating-base rows: the foot forces at the CoP points balance gravity exactly
    from pydrake.multibody.tree import JacobianWrtVariable

    mass = plant.CalcTotalMass(ctx)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    soles = [
        plant.GetFrameByName(f"{s}_sole").CalcPoseInWorld(ctx).translation()
        for s in ("right", "left")
    ]
    shift = com - 0.5 * (soles[0] + soles[1])
    shift[2] = 0
    for s, p_sole in zip(("right", "left"), soles, strict=True):
        foot = plant.GetBodyByName(f"{s}_foot")
        p = foot.EvalPoseInWorld(ctx).inverse().multiply(p_sole + shift)
        J = plant.CalcJacobianTranslationalVelocity(
            ctx,
            JacobianWrtVariable.kV,
            foot.body_frame(),
            p,
            plant.world_frame(),
            plant.world_frame(),
        )
        tau += J.T @ np.array([0, 0, 0.5 * mass * G])
    assert np.max(np.abs(tau)) < 1e-9


def test_pd_term_hand_computed(setup):
    plant, rider, q0, gains, ctrl = setup
    ctx = _context(plant, q0)
    q = plant.GetPositions(ctx).copy()
    v = np.zeros(plant.num_velocities())
    j = plant.GetJointByName("right_knee_flexion")
    q[j.position_start()] += 0.1
    v[j.velocity_start()] = -0.5
    D = dict(zip(ctrl.joint_names, ctrl.pd_torques(q, v), strict=True))
    kp, kd = gains["right_knee_flexion"]
    assert D["right_knee_flexion"] == pytest.approx(-(kp * 0.1 + kd * -0.5))
    assert all(abs(D[n]) < 1e-12 for n in D if n != "right_knee_flexion")


def test_system_output_is_S_plus_D(setup):
    plant, rider, q0, gains, ctrl = setup
    ctx = _context(plant, q0)
    q = plant.GetPositions(ctx).copy()
    j = plant.GetJointByName("left_hip_flexion")
    q[j.position_start()] += 0.05
    v = np.zeros(plant.num_velocities())
    v[j.velocity_start()] = 0.2
    sys_ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port().FixValue(sys_ctx, np.concatenate([q, v]))
    out = ctrl.get_output_port().Eval(sys_ctx)
    plant.SetPositions(ctx, q)
    expected = ctrl.static_torques(ctx) + ctrl.pd_torques(q, v)
    np.testing.assert_allclose(out, expected, atol=1e-12)
    only_s = RiderJointController(plant, rider, q0, gains, include_pd=False, gravity_mps2=G)
    c2 = only_s.CreateDefaultContext()
    only_s.get_input_port().FixValue(c2, np.concatenate([q, v]))
    np.testing.assert_allclose(
        only_s.get_output_port().Eval(c2), ctrl.static_torques(ctx), atol=1e-12
    )
