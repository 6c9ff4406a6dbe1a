"""The anatomical rider on the scooter: placement, hand loops, foot contact, controller, state.

Used by :mod:`scooter_drake.diagram` when ``config.model.rider == "anatomical"``:

* :func:`add_anatomical_rider` (before ``Finalize``): parses ``sdf/rider.sdf`` (the collision
  geometries of the feet get ``drake:proximity_properties`` on the fly, the SDF file is not
  edited), registers the deck-top contact plane on the deck, closes each hand onto the handlebar
  with a revolute pair (two ball constraints on the bar axis, 2 x ``HAND_POINT_HALF_SPACING_M``
  apart), and gives every rider actuator its PD gains when SAP applies the PD implicitly.
* :func:`add_rider_systems` (after ``Finalize``): the joint controller T = S + D
  (:mod:`scooter_drake.systems.joint_control`; with ``numerics.static_term_period_s`` > 0, S
  sampled into a ZeroOrderHold with its first-order change in between, see
  :func:`_controller_torques`), the desired state of the implicit PD, the virtual
  gyroscopes (:mod:`scooter_drake.systems.imu`) and their loggers.
* :func:`set_rider_initial_state`: rider in the Table 5 posture, soles on the deck top (sunk by
  the static contact deflection), the hands on the grips, at rest.

Placement: the midpoint of the two sole centres (the "sole frame" of
:func:`scooter_drake.models.rider_geometry.grip_points_in_rider_frame`, axes of the right sole)
is put on the deck top, on the deck's centre line, at the x where the rider's grip points lie
under the handlebar grips (x_D = x_grip - 0.429 m), with the sole frame's axes along the deck's.

Degrees of freedom: Drake counts 5 (scooter) + 6 (floating trunk) + 31 (revolute rider DoFs) =
42 generalized velocities. Each hand-handlebar revolute is two ball constraints = 6 scalar
equations of which 5 are independent (the distance between the two points along the common axis
is fixed on both bodies already), so 42 - 2 x 5 = 32 DoF, the paper's count (33 with the lumbar
variant sdf/rider_lumbar.sdf). SAP treats the redundant equation by its regularisation.
Foot-deck contact is unilateral and removes no DoF.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains

from scooter_drake.config import resolve_model_path
from scooter_drake.models import rider_geometry as rg

DRAKE_NS = "http://drake.mit.edu"
HAND_POINT_HALF_SPACING_M = 0.025  # the two ball constraints of a hand are 5 cm apart on the bar
DECK_TOP_OFFSET_M = 0.020  # deck top above the deck frame D (sdf/scooter.sdf, frame deck_top)
# Contact plane on the deck: the deck board is 0.60 x 0.16 m, but the rider's feet (Table 4 foot
# boxes 0.23 m wide at y = +-0.10) span y = -0.215..0.215. The scooter is an in-plane model, so
# the plane is made wide enough to carry both feet in the paper's parallel stance.
DECK_CONTACT_SIZE_M = (0.60, 0.50, 0.040)
DECK_CONTACT_CENTRE_IN_D_M = (0.05, 0.0, 0.0)

SIDES = ("right", "left")


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """Foot-deck contact (see scooter_drake/rider.py for the choice)."""

    model: str = "point"  # "point": 4 sole spheres per foot; "hydroelastic": compliant foot boxes
    friction: float = 0.9  # Coulomb, static = dynamic (shoe sole on deck grip tape)
    point_stiffness_N_per_m: float = 2.0e5  # per sole sphere (8 spheres: ~0.5 mm static sink)
    relaxation_time_s: float = 0.01  # SAP's linear dissipation time scale
    hydroelastic_modulus_Pa: float = 5.0e6  # compliant foot boxes (rubber sole)
    deck_stiffness_N_per_m: float = 1.0e8  # deck plane, in series with the feet: nearly rigid


@dataclasses.dataclass
class RiderInfo:
    """What the rest of the diagram needs to know about the rider (systems['rider'])."""

    instance: object  # ModelInstanceIndex
    q0: dict  # joint name -> reference angle [rad] (Table 5)
    gains: dict  # joint name -> (kp, kd)
    X_DS: RigidTransform  # sole frame in the deck frame at placement (before the contact sink)
    X_ST: RigidTransform  # trunk frame in the sole frame, reference posture
    static_sink_m: float  # soles start this far into the deck plane (static contact deflection)
    hand_points: dict  # side -> list of (p_hand (in hand frame), p_bar (in upper_column frame))
    pd_mode: str  # "implicit" (SAP PD actuators) or "explicit" (PD in the controller)
    extra_stiffness: dict  # joint name -> extra kp added to the Table 6 / default kp [N m/rad]
    default_gains: (
        dict  # joint name -> (kp, kd) of the rider parameters (config.model.rider_params)
    )


# ---------------------------------------------------------------------------------------------
# Reference kinematics of the standalone rider (trunk frame = world)
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def reference_kinematics(sdf_path: str | None = None):
    """Reference posture (Table 5) kinematics of the standalone rider.

    Returns a dict with: 'X_ST' (trunk in sole frame), 'grip_in_sole' {side: p}, 'R_SH'
    {side: rotation of the hand in the sole frame}, 'p_HG' {side: grip point in the hand frame},
    'com_in_sole' (whole-body centre of mass), 'mass'.
    """
    plant = rg._build_plant(sdf_path)
    ctx = plant.CreateDefaultContext()
    rg.set_posture(plant, ctx, rg.reference_posture(lumbar=plant.HasJointNamed("lumbar_flexion")))
    X_WR = plant.GetFrameByName("right_sole").CalcPoseInWorld(ctx)
    X_WL = plant.GetFrameByName("left_sole").CalcPoseInWorld(ctx)
    X_WS = RigidTransform(X_WR.rotation(), 0.5 * (X_WR.translation() + X_WL.translation()))
    X_SW = X_WS.inverse()
    out = {"X_ST": X_SW.multiply(plant.GetBodyByName("trunk").EvalPoseInWorld(ctx))}
    out["grip_in_sole"], out["R_SH"], out["p_HG"] = {}, {}, {}
    for side in SIDES:
        grip = plant.GetFrameByName(f"{side}_grip")
        hand = plant.GetBodyByName(f"{side}_hand")
        out["grip_in_sole"][side] = X_SW.multiply(grip.CalcPoseInWorld(ctx).translation())
        out["R_SH"][side] = X_SW.rotation().multiply(hand.EvalPoseInWorld(ctx).rotation())
        out["p_HG"][side] = grip.GetFixedPoseInBodyFrame().translation()
    out["com_in_sole"] = X_SW.multiply(plant.CalcCenterOfMassPositionInWorld(ctx))
    out["mass"] = plant.CalcTotalMass(ctx)
    return out


def rider_com_in_deck(config=None) -> np.ndarray:
    """Whole-body CoM of the anatomical rider in the deck frame D, Table 5 posture, as placed."""
    kin = reference_kinematics()
    return _sole_in_deck(kin).multiply(kin["com_in_sole"])


def _grip_in_upper_column() -> dict:
    """Grip frames of sdf/scooter.sdf in the upper_column frame and the column in D."""
    plant = MultibodyPlant(0.0)
    from pydrake.multibody.parsing import Parser

    Parser(plant).AddModels(str(resolve_model_path("package://scooter_drake/scooter.sdf")))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    deck = plant.GetBodyByName("deck")
    column = plant.GetBodyByName("upper_column")
    X_DW = deck.EvalPoseInWorld(ctx).inverse()
    out = {"X_DU": X_DW.multiply(column.EvalPoseInWorld(ctx))}
    for side in SIDES:
        out[side] = plant.GetFrameByName(f"grip_{side}").GetFixedPoseInBodyFrame().translation()
    return out


@functools.lru_cache(maxsize=1)
def _scooter_grips():
    return _grip_in_upper_column()


def _sole_in_deck(kin) -> RigidTransform:
    """Sole frame in D: on the deck top, centre line, x such that the grips lie under the bar."""
    grips = _scooter_grips()
    X_DU = grips["X_DU"]
    x_bar = np.mean([X_DU.multiply(grips[s])[0] for s in SIDES])
    x_hand = np.mean([kin["grip_in_sole"][s][0] for s in SIDES])
    return RigidTransform([x_bar - x_hand, 0.0, DECK_TOP_OFFSET_M])


# ---------------------------------------------------------------------------------------------
# Model building
# ---------------------------------------------------------------------------------------------


def _proximity_xml(parent: ET.Element, contact: ContactParams, compliant_hydro: bool) -> None:
    props = ET.SubElement(parent, f"{{{DRAKE_NS}}}proximity_properties")
    if compliant_hydro:
        ET.SubElement(props, f"{{{DRAKE_NS}}}compliant_hydroelastic")
        ET.SubElement(props, f"{{{DRAKE_NS}}}hydroelastic_modulus").text = repr(
            contact.hydroelastic_modulus_Pa
        )
    else:
        ET.SubElement(props, f"{{{DRAKE_NS}}}point_contact_stiffness").text = repr(
            contact.point_stiffness_N_per_m
        )
    ET.SubElement(props, f"{{{DRAKE_NS}}}relaxation_time").text = repr(contact.relaxation_time_s)
    ET.SubElement(props, f"{{{DRAKE_NS}}}mu_dynamic").text = repr(contact.friction)
    ET.SubElement(props, f"{{{DRAKE_NS}}}mu_static").text = repr(contact.friction)


def rider_sdf_text(sdf_path, contact: ContactParams) -> str:
    """rider.sdf with the foot collisions of the chosen contact model and their properties.

    Kept per version of the file (path, modification time, size) and contact model: every
    diagram build asks for it, and rewriting the XML took about 50 ms of a tuning evaluation's
    300 ms (measured with cProfile, issue 17)."""
    path = pathlib.Path(sdf_path)
    stat = path.stat()
    return _rider_sdf_text(str(path.resolve()), stat.st_mtime_ns, stat.st_size, contact)


@functools.lru_cache(maxsize=8)
def _rider_sdf_text(sdf_path: str, mtime_ns: int, size: int, contact: ContactParams) -> str:
    ET.register_namespace("drake", DRAKE_NS)
    text = pathlib.Path(sdf_path).read_text()
    head, body = text.split("<sdf ", 1)
    if "xmlns:drake" not in body.split(">", 1)[0]:
        body = f'xmlns:drake="{DRAKE_NS}" ' + body  # the generated file uses drake: undeclared
    root = ET.fromstring("<sdf " + body)
    for link in root.iter("link"):
        for collision in list(link.findall("collision")):
            name = collision.get("name")
            is_box = name.endswith("_sole_box")
            is_sphere = name.endswith("_sphere") and "_sole_" in name
            keep = (contact.model == "hydroelastic" and is_box) or (
                contact.model == "point" and is_sphere
            )
            if not keep:
                link.remove(collision)
                continue
            _proximity_xml(collision, contact, compliant_hydro=contact.model == "hydroelastic")
    return ET.tostring(root, encoding="unicode")


def _deck_properties(contact: ContactParams) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=None,
        point_stiffness=contact.deck_stiffness_N_per_m,
        friction=CoulombFriction(contact.friction, contact.friction),
        properties=props,
    )
    props.AddProperty("material", "relaxation_time", contact.relaxation_time_s)
    if contact.model == "hydroelastic":
        AddRigidHydroelasticProperties(properties=props)
    return props


def contact_params(config) -> ContactParams:
    m = config.model
    return ContactParams(model=m.rider_contact, friction=m.rider_foot_friction)


def add_anatomical_rider(plant: MultibodyPlant, parser, config, scooter) -> RiderInfo:
    """Add the rider, its contact with the deck and the hand loops (before Finalize)."""
    contact = contact_params(config)
    sdf_path = resolve_model_path(config.model.rider_sdf)
    (rider,) = parser.AddModelsFromString(rider_sdf_text(sdf_path, contact), "sdf")
    deck = plant.GetBodyByName("deck", scooter)
    plant.RegisterCollisionGeometry(
        deck,
        RigidTransform(np.asarray(DECK_CONTACT_CENTRE_IN_D_M)),
        Box(*DECK_CONTACT_SIZE_M),
        "deck_top_contact",
        _deck_properties(contact),
    )

    kin = reference_kinematics(str(sdf_path))
    total = kin["mass"]
    if contact.model == "point":
        sink = total * config.gravity_mps2 / (8 * contact.point_stiffness_N_per_m)
    else:
        sink = 0.0
    X_DS = _sole_in_deck(kin)
    X_DS_sunk = RigidTransform(X_DS.translation() - [0.0, 0.0, sink])
    grips = _scooter_grips()
    X_UD = grips["X_DU"].inverse()
    column = plant.GetBodyByName("upper_column", scooter)
    bar_axis_U = np.array([0.0, 1.0, 0.0])  # handlebar axis in the upper_column frame
    hand_points = {}
    for side in SIDES:
        hand = plant.GetBodyByName(f"{side}_hand", rider)
        # bar axis in the hand frame at the reference posture (sole frame axes = deck axes)
        R_HD = kin["R_SH"][side].inverse()
        axis_H = R_HD.multiply(X_UD.rotation().inverse().multiply(bar_axis_U))
        # The bar-side points sit where the hand's grip point is in the initial state: on the
        # bar axis, within 1 mm of the nominal grip frame (grip_offsets() reports by how much).
        p_U_grip = X_UD.multiply(X_DS_sunk.multiply(kin["grip_in_sole"][side]))
        pairs = []
        for sign in (-1.0, 1.0):
            p_H = kin["p_HG"][side] + sign * HAND_POINT_HALF_SPACING_M * axis_H
            p_U = p_U_grip + sign * HAND_POINT_HALF_SPACING_M * bar_axis_U
            plant.AddBallConstraint(hand, p_H, column, p_U)
            pairs.append((p_H, p_U))
        hand_points[side] = pairs

    params = rg.load_rider_params(resolve_model_path(config.model.rider_params))
    q0 = rg.reference_posture(params, lumbar=plant.HasJointNamed("lumbar_flexion", rider))
    _check_dofs_exist(config, q0, sdf_path)
    defaults = {name: (params.gains[name].kp, params.gains[name].kd) for name in q0}
    gains, extra = joint_gains(config, q0, defaults)
    pd_mode = config.model.rider_pd
    if pd_mode == "implicit":
        for actuator in _rider_actuators(plant, rider):
            kp, kd = gains[actuator.joint().name()]
            actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))

    return RiderInfo(
        instance=rider,
        q0=q0,
        gains=gains,
        default_gains=defaults,
        X_DS=X_DS,
        X_ST=kin["X_ST"],
        static_sink_m=sink,
        hand_points=hand_points,
        pd_mode=pd_mode,
        extra_stiffness=extra,
    )


def _check_dofs_exist(config, q0, sdf_path) -> None:
    """Every DoF the config gives gains or stiffness for exists in the rider model (a
    lumbar_flexion entry with the rigid-trunk rider.sdf would otherwise be ignored silently)."""
    present = {name.removeprefix("right_").removeprefix("left_") for name in q0}
    m = config.model
    for field, mapping in (
        ("rider_gains", m.rider_gains),
        ("rider_extra_stiffness_by_joint_Nm_per_rad", m.rider_extra_stiffness_by_joint_Nm_per_rad),
        ("rider_extra_damping_by_joint_s", m.rider_extra_damping_by_joint_s),
    ):
        for dof in mapping:
            if dof not in present:
                raise ValueError(
                    f"model {field}.{dof} = {mapping[dof]!r}: the rider model {sdf_path} has no "
                    f"joint {dof!r} (lumbar_flexion exists only in rider_lumbar.sdf)"
                )


def joint_gains(config, q0: dict, defaults: dict) -> tuple[dict, dict]:
    """PD gains of every rider joint, ``{name: (kp [N m/rad], kd [N m s/rad])}``, and the extra
    posture stiffness in them (:func:`extra_stiffness`): the config's Table 6 gains
    (``model.rider_gains``, side-less DoF names) where given, else ``defaults``."""
    extra = extra_stiffness(config, q0)
    gains = {}
    for name in q0:
        kp, kd = defaults[name]
        dof = name.removeprefix("right_").removeprefix("left_")
        if dof in config.model.rider_gains:  # Table 6 DoFs: the config's (tunable) gains
            kp, kd = config.model.rider_gains[dof]
        k_extra = extra.get(name, 0.0)
        damping_s = config.model.rider_extra_damping_by_joint_s.get(
            dof, config.model.rider_extra_damping_s
        )
        gains[name] = (kp + k_extra, kd + k_extra * damping_s)
    return gains, extra


def set_rider_gains(plant: MultibodyPlant, info: RiderInfo, config) -> bool:
    """Give the implicit PD actuators of a built rider the gains of ``config`` (which must differ
    from the config the rider was built with in its gains only), so that a tuning evaluation
    needs no new diagram. Drake reads the actuators' gains when it creates a context (measured:
    a context made after the change simulates exactly as a diagram built with the new gains,
    ``tests/test_diagram_reuse.py``). Returns False, changing nothing, where the built diagram
    cannot take them: an explicit PD (the gains are in the controller system) or a joint whose
    controller the new gains would add or remove (zero gains). (The joint controller's own
    ``kp``, ``kd``, used only by the explicit PD, keep the values of the build.)"""
    if info.pd_mode != "implicit":
        return False
    gains, extra = joint_gains(config, info.q0, info.default_gains)
    actuators = _rider_actuators(plant, info.instance)
    if not all(a.has_controller() and max(gains[a.joint().name()]) > 0 for a in actuators):
        return False
    for actuator in actuators:
        kp, kd = gains[actuator.joint().name()]
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    info.gains, info.extra_stiffness = gains, extra
    return True


def _rider_actuators(plant: MultibodyPlant, rider) -> list:
    """The rider's joint actuators (mutable; GetJointActuatorIndices(instance) is empty before
    Finalize, so every actuator is scanned)."""
    actuators = (
        plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        for i in range(plant.num_actuators())
    )
    return [a for a in actuators if a.model_instance() == rider]


def extra_stiffness(config, q0) -> dict:
    """Extra posture stiffness per joint [N m/rad]: config.model.rider_extra_stiffness_Nm_per_rad
    on the sagittal DoFs of ankles, knees, hips, rider_arm_extra_stiffness_Nm_per_rad on every
    shoulder, elbow and wrist DoF (0, 0 = the paper's gains only); an entry of
    rider_extra_stiffness_by_joint_Nm_per_rad (side-less DoF name) replaces the group value on
    that DoF, both sides. The damping added with it is k_extra x the DoF's damping time
    (rider_extra_damping_by_joint_s, else rider_extra_damping_s)."""
    legs = config.model.rider_extra_stiffness_Nm_per_rad
    arms = config.model.rider_arm_extra_stiffness_Nm_per_rad
    by_joint = config.model.rider_extra_stiffness_by_joint_Nm_per_rad
    out = {}
    for name in q0:
        if legs > 0 and any(
            name.endswith(s) for s in ("ankle_flexion", "knee_flexion", "hip_flexion")
        ):
            out[name] = legs
        if arms > 0 and any(s in name for s in ("shoulder", "elbow", "wrist")):
            out[name] = arms
        dof = name.removeprefix("right_").removeprefix("left_")
        if dof in by_joint:
            if by_joint[dof] > 0:
                out[name] = float(by_joint[dof])
            else:
                out.pop(name, None)
    return out


# ---------------------------------------------------------------------------------------------
# After Finalize
# ---------------------------------------------------------------------------------------------


def add_rider_systems(build) -> dict:
    """Controller, implicit-PD desired state, gyroscopes; returns loggers to merge.

    ``build`` is the builder's :class:`~scooter_drake.effects.base.BuildContext`; the effects'
    ``rider_torques`` hooks add to the controller's torques."""
    builder, plant, config, systems = build.builder, build.plant, build.config, build.systems
    from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput

    from scooter_drake.systems.imu import add_rider_gyroscopes
    from scooter_drake.systems.joint_control import RiderJointController

    info: RiderInfo = systems["rider"]
    period = config.numerics.static_term_hold_s()
    controller = builder.AddSystem(
        RiderJointController(
            plant,
            info.instance,
            info.q0,
            info.gains,
            include_pd=info.pd_mode == "explicit" and period == 0.0,
            gravity_mps2=config.gravity_mps2,
        )
    )
    controller.set_name("rider_joint_control")
    builder.Connect(plant.get_state_output_port(), controller.get_input_port())
    torques = _controller_torques(builder, plant, controller, info, period)
    if period > 0.0:
        systems["rider_static_term_hold"] = torques[0].get_system()
        if STATIC_TERM_CORRECTION:
            systems["rider_static_term_slope"] = torques[1].get_system()
    for effect, values in systems.get("effects", ()):
        torques += effect.rider_torques(build, values)
    torque = torques[0]
    if len(torques) > 1:  # effects' torques (e.g. a reflex delay) add to the controller's
        adder = builder.AddSystem(Adder(len(torques), torque.size()))
        adder.set_name("rider_torque_sum")
        for number, port in enumerate(torques):
            builder.Connect(port, adder.get_input_port(number))
        torque = adder.get_output_port()
    builder.Connect(torque, plant.get_actuation_input_port(info.instance))
    if info.pd_mode == "implicit":
        desired = np.concatenate([controller.q0_actuators, np.zeros(len(controller.q0_actuators))])
        source = builder.AddSystem(ConstantVectorSource(desired))
        source.set_name("rider_desired_state")
        builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(info.instance))
    systems["rider_joint_control"] = controller
    gyros = add_rider_gyroscopes(builder, plant, info.instance)
    systems["rider_gyroscopes"] = gyros
    loggers = {}
    for segment, gyro in gyros.items():
        loggers[f"gyro_{segment}"] = LogVectorOutput(
            gyro.get_output_port(), builder, config.numerics.log_period_s
        )
    return loggers


# Between the samples of a held S, add the first-order change dS/dq (q - q_s), dS/dq taken once
# at the reference posture (a C++ MatrixGain): a plain hold (False) moves the peaks by more than
# 1 % already at 4 ms (experiments/static_term_rate.py).
STATIC_TERM_CORRECTION = True


def _controller_torques(builder, plant, controller, info, period: float) -> list:
    """Output ports whose sum is the controller's T.

    Period 0: the controller itself (S, and D when explicit, every step). Period P > 0: S
    through a ``ZeroOrderHold`` sampled every P (Python runs only at the samples), as
    S(q_s) - K q_s held plus K q live (K = dS/dq at the reference posture, C++ ``MatrixGain``s),
    so that T = S(q_s) + K (q - q_s); with the explicit PD, D as a ``MatrixGain`` of the plant
    state plus a constant."""
    from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain, ZeroOrderHold

    if period == 0.0:
        return [controller.get_output_port()]
    state = plant.get_state_output_port()
    size = controller.get_output_port().size()
    hold = builder.AddSystem(ZeroOrderHold(period, size))
    hold.set_name("rider_static_term_hold")
    ports = [hold.get_output_port()]
    if STATIC_TERM_CORRECTION:
        context = plant.CreateDefaultContext()
        _place_rider(plant, context, info)
        jacobian = controller.static_jacobian(context)
        gain = np.hstack([jacobian, np.zeros((size, plant.num_velocities()))])
        live, minus = (builder.AddSystem(MatrixGain(sign * gain)) for sign in (1.0, -1.0))
        live.set_name("rider_static_term_slope")
        minus.set_name("rider_static_term_slope_at_sample")
        sampled = builder.AddSystem(Adder(2, size))
        sampled.set_name("rider_static_term_sampled")
        for number, system in enumerate((controller, minus)):
            builder.Connect(system.get_output_port(), sampled.get_input_port(number))
        for system in (live, minus):
            builder.Connect(state, system.get_input_port())
        builder.Connect(sampled.get_output_port(), hold.get_input_port())
        ports.append(live.get_output_port())
    else:
        builder.Connect(controller.get_output_port(), hold.get_input_port())
    if info.pd_mode == "explicit":
        gain, offset = controller.pd_affine()
        pd = builder.AddSystem(MatrixGain(gain))
        pd.set_name("rider_pd")
        builder.Connect(state, pd.get_input_port())
        constant = builder.AddSystem(ConstantVectorSource(offset))
        constant.set_name("rider_pd_reference")
        ports += [pd.get_output_port(), constant.get_output_port()]
    return ports


def set_static_term_hold(built, context) -> None:
    """Latch the held S (if any) at the plant state of ``context``: the hold's first sample is
    taken at the first step, after the plant's first step has read the hold (Drake updates the
    two at the same instant), so the hold starts from this value rather than from zero."""
    hold = built.systems.get("rider_static_term_hold")
    if hold is None:
        return
    controller = built.systems["rider_joint_control"]
    plant_context = built.plant.GetMyContextFromRoot(context)
    value = controller.static_torques(plant_context)
    slope = built.systems.get("rider_static_term_slope")
    if slope is not None:  # the hold holds S(q) - K q
        value = value - slope.D() @ built.plant.get_state_output_port().Eval(plant_context)
    hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), value)


def set_rider_initial_state(built, context) -> None:
    """Rider at rest in the Table 5 posture, soles on the deck top, hands on the grips.

    Call after the scooter's initial state is set (the deck pose is read from ``context``).
    """
    _place_rider(
        built.plant, built.plant.GetMyMutableContextFromRoot(context), built.systems["rider"]
    )
    set_static_term_hold(built, context)


def _place_rider(plant, ctx, info: RiderInfo) -> None:
    """Rider of ``info`` at rest in the Table 5 posture on the deck of the plant context."""
    X_WD = plant.GetBodyByName("deck").EvalPoseInWorld(ctx)
    X_DS = RigidTransform(info.X_DS.translation() - [0.0, 0.0, info.static_sink_m])
    X_WT = X_WD.multiply(X_DS).multiply(info.X_ST)
    for name, q in info.q0.items():
        plant.GetJointByName(name, info.instance).set_angle(ctx, q)
    plant.SetFreeBodyPose(ctx, plant.GetBodyByName("trunk", info.instance), X_WT)
    velocities = plant.GetVelocities(ctx, info.instance)
    plant.SetVelocities(ctx, info.instance, np.zeros_like(velocities))


def hand_errors(plant, plant_context, info: RiderInfo) -> dict:
    """Distance [m] between each hand's constraint points and its bar points, per side (max)."""
    column = plant.GetBodyByName("upper_column")
    X_WU = column.EvalPoseInWorld(plant_context)
    out = {}
    for side, pairs in info.hand_points.items():
        X_WH = plant.GetBodyByName(f"{side}_hand", info.instance).EvalPoseInWorld(plant_context)
        out[side] = max(
            np.linalg.norm(X_WH.multiply(p_H) - X_WU.multiply(p_U)) for p_H, p_U in pairs
        )
    return out


def grip_offsets(plant, plant_context, info: RiderInfo) -> dict:
    """Distance [m] between each hand's grip point (Table 4) and the bar's grip frame."""
    out = {}
    for side in SIDES:
        p_hand = (
            plant.GetFrameByName(f"{side}_grip", info.instance)
            .CalcPoseInWorld(plant_context)
            .translation()
        )
        p_bar = plant.GetFrameByName(f"grip_{side}").CalcPoseInWorld(plant_context).translation()
        out[side] = float(np.linalg.norm(p_hand - p_bar))
    return out
