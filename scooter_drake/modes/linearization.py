"""The finite-difference step map of the scooter diagram and its reduction.

:func:`linearize_step` takes the central-difference Jacobian of one diagram step about a state,
in the tangent coordinates, with the neutral and cyclic directions removed and the perturbations
inside the hand-constraint null space (see :mod:`scooter_drake.modes`);
:func:`cruise_linearization` does it about the saved steady cruise. The result,
:class:`Linearization`, also holds the mass matrix and the body Jacobians that the modal
analysis of :mod:`scooter_drake.modes.modal` weighs the modes with.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram, ScooterDiagram

__all__ = ["Linearization", "linearize_step", "cruise_linearization"]


class _StepMap:
    """One diagram step from a given plant state, at a fixed time on the plant's step grid."""

    def __init__(self, built: ScooterDiagram, context):
        self.built = built
        self.plant = built.plant
        self.dt = built.config.numerics.time_step_s
        if context.num_discrete_state_groups() != 1:
            raise RuntimeError(
                f"expected the plant state as the only discrete state of the diagram, found "
                f"{context.num_discrete_state_groups()} groups"
            )
        # On the plant's step grid, so that exactly one periodic update happens per step.
        self.t0 = round(context.get_time() / self.dt) * self.dt
        self.context = built.diagram.CreateDefaultContext()
        self.context.SetTimeStateAndParametersFrom(context)
        self.simulator = Simulator(built.diagram, self.context)
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.steps = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.context.SetTime(self.t0)
        self.context.get_mutable_discrete_state(0).SetFromVector(x)
        self.simulator.Initialize()
        self.simulator.AdvanceTo(self.t0 + self.dt)
        self.steps += 1
        return np.array(self.context.get_discrete_state(0).value(), copy=True)


@dataclasses.dataclass
class Linearization:
    """Finite-difference linearisation of the step map, reduced as :mod:`scooter_drake.modes`
    describes.

    ``A`` acts on reduced coordinates ``y``; the tangent vector ``[dtheta; dv]`` is ``basis @ y``.
    """

    A: np.ndarray
    basis: np.ndarray  # (2 nv, r), orthonormal columns
    time_step_s: float
    velocity_names: list[str]
    mass_matrix: np.ndarray  # M at the linearisation point (nv x nv)
    body_jacobians: list  # per body: (mass, world inertia about CoM, J_spatial 6 x nv, is_rider)
    rider_terms: list  # per rider body: (mass, inertia in deck frame, J relative to the deck)
    rider_com_jacobian: np.ndarray | None  # (3, nv) rider CoM velocity rel. deck, deck frame
    constraint_leak: float  # relative norm of the response outside the constraint subspace
    removed: list[str]  # the neutral / cyclic position directions taken out
    steps: int  # diagram steps taken


def _null_space(matrix: np.ndarray, size: int, rtol: float = 1e-9) -> tuple[np.ndarray, int]:
    """Orthonormal basis of the null space of ``matrix`` (rows x size) and its rank."""
    if matrix.shape[0] == 0:
        return np.eye(size), 0
    _, sigma, vt = np.linalg.svd(matrix)
    rank = int(np.sum(sigma > rtol * max(sigma.max(), 1.0)))
    return vt[rank:].T.copy(), rank


def _hand_constraint_jacobian(built: ScooterDiagram, plant_context) -> np.ndarray:
    """J_c (3 per ball constraint x nv): relative velocity of the hand and bar points."""
    plant = built.plant
    rider = built.systems.get("rider")
    rows = []
    if rider is None:
        return np.zeros((0, plant.num_velocities()))
    column = plant.GetBodyByName("upper_column")
    world = plant.world_frame()
    for side, pairs in rider.hand_points.items():
        hand = plant.GetBodyByName(f"{side}_hand", rider.instance)
        for p_H, p_U in pairs:
            j_hand = plant.CalcJacobianTranslationalVelocity(
                plant_context, JacobianWrtVariable.kV, hand.body_frame(), p_H, world, world
            )
            j_bar = plant.CalcJacobianTranslationalVelocity(
                plant_context, JacobianWrtVariable.kV, column.body_frame(), p_U, world, world
            )
            rows.append(j_hand - j_bar)
    return np.vstack(rows)


def _bodies(plant):
    from pydrake.multibody.tree import BodyIndex

    out = []
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        if body.index() == plant.world_body().index():
            continue
        out.append(body)
    return out


def _uniform_x_translation(plant, plant_context) -> np.ndarray:
    """Generalized velocity that translates every body along world x at 1 m/s, no rotation."""
    world = plant.world_frame()
    rows, target = [], []
    for body in _bodies(plant):
        J = plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3), world, world
        )
        rows.append(J)
        target.append([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    J_all, b = np.vstack(rows), np.concatenate(target)
    u, *_ = np.linalg.lstsq(J_all, b, rcond=None)
    residual = np.linalg.norm(J_all @ u - b)
    if residual > 1e-9:
        raise RuntimeError(f"no generalized velocity translates the whole model (res {residual})")
    return u


def _body_terms(built: ScooterDiagram, plant_context):
    plant = built.plant
    rider = built.systems.get("rider")
    rider_instance = None if rider is None else rider.instance
    world = plant.world_frame()
    terms = []
    for body in _bodies(plant):
        inertia = body.CalcSpatialInertiaInBodyFrame(plant_context)
        mass = inertia.get_mass()
        if mass <= 0.0:
            continue
        p_BoBcm = inertia.get_com()
        R_WB = body.EvalPoseInWorld(plant_context).rotation().matrix()
        I_Bcm_B = inertia.Shift(p_BoBcm).CalcRotationalInertia().CopyToFullMatrix3()
        I_W = R_WB @ I_Bcm_B @ R_WB.T
        J = plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, body.body_frame(), p_BoBcm, world, world
        )
        terms.append((mass, I_W, J, body.model_instance() == rider_instance))
    return terms


def _rider_relative_terms(built: ScooterDiagram, plant_context):
    """Per rider body (mass, inertia about its CoM in the deck frame, 6 x nv Jacobian of its
    spatial velocity relative to the deck, in the deck frame), and the 3 x nv Jacobian of the
    rider's CoM velocity relative to the deck (deck frame). Empty for the welded lumped rider."""
    plant = built.plant
    rider = built.systems.get("rider")
    if rider is None:
        return [], None
    world = plant.world_frame()
    deck = plant.GetBodyByName("deck")
    X_WD = deck.EvalPoseInWorld(plant_context)
    R_DW = X_WD.rotation().inverse().matrix()
    X_DW = X_WD.inverse()
    rotate = np.zeros((6, 6))
    rotate[:3, :3] = rotate[3:, 3:] = R_DW

    def relative(frame, p_frame_point, p_W):
        J_body = plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, frame, p_frame_point, world, world
        )
        J_deck = plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            deck.body_frame(),
            X_DW.multiply(p_W),
            world,
            world,
        )
        return rotate @ (J_body - J_deck)

    terms = []
    for body in _bodies(plant):
        if body.model_instance() != rider.instance:
            continue
        inertia = body.CalcSpatialInertiaInBodyFrame(plant_context)
        mass = inertia.get_mass()
        if mass <= 0.0:
            continue
        p_BoBcm = inertia.get_com()
        X_WB = body.EvalPoseInWorld(plant_context)
        R_DB = R_DW @ X_WB.rotation().matrix()
        I_B = inertia.Shift(p_BoBcm).CalcRotationalInertia().CopyToFullMatrix3()
        terms.append(
            (mass, R_DB @ I_B @ R_DB.T, relative(body.body_frame(), p_BoBcm, X_WB @ p_BoBcm))
        )
    p_WC = plant.CalcCenterOfMassPositionInWorld(plant_context, [rider.instance])
    J_com = plant.CalcJacobianCenterOfMassTranslationalVelocity(
        plant_context, [rider.instance], JacobianWrtVariable.kV, world, world
    )
    J_deck_point = plant.CalcJacobianTranslationalVelocity(
        plant_context,
        JacobianWrtVariable.kV,
        deck.body_frame(),
        X_DW.multiply(p_WC),
        world,
        world,
    )
    return terms, R_DW @ (J_com - J_deck_point)


def _reduced_basis(plant, plant_context, J_c: np.ndarray) -> tuple[np.ndarray, int, list[str]]:
    """Orthonormal basis (2 nv x r) of the reduced tangent space, the number of its position
    columns, and the names of the neutral / cyclic position directions taken out.

    Velocity directions: the null space of the hand constraints ``J_c``; position directions:
    that null space minus the neutral x translation and the two wheel angles.
    """
    nv = plant.num_velocities()
    N_c, _ = _null_space(J_c, nv)
    neutral = [_uniform_x_translation(plant, plant_context)]
    removed = ["uniform x translation (deck_x with the rider)"]
    for wheel in ("front", "rear"):
        e = np.zeros(nv)
        e[plant.GetJointByName(f"{wheel}_wheel_spin").velocity_start()] = 1.0
        neutral.append(e)
        removed.append(f"{wheel}_wheel_spin angle")
    V = np.column_stack(neutral)
    # Position directions: constraint null space minus the neutral ones (all lie inside it).
    if np.linalg.norm(J_c @ V) > 1e-9 * max(np.linalg.norm(J_c), 1.0):
        raise RuntimeError("a neutral direction violates the hand constraints")
    coefficients, _ = _null_space(V.T @ N_c, N_c.shape[1])
    P_pos = N_c @ coefficients
    r_q, r_v = P_pos.shape[1], N_c.shape[1]
    basis = np.zeros((2 * nv, r_q + r_v))
    basis[:nv, :r_q] = P_pos
    basis[nv:, r_q:] = N_c
    return basis, r_q, removed


def _tangent_response(
    step: _StepMap, ctx0, basis: np.ndarray, r_q: int, h_q: float, h_v: float
) -> np.ndarray:
    """Central differences of the step map about the plant state of ``ctx0`` along each basis
    column (steps ``h_q`` for the ``r_q`` position columns, ``h_v`` for the velocity ones): the
    full tangent response ``[dtheta; dv]`` after one step, one column per reduced direction."""
    plant = step.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    x0 = plant.GetPositionsAndVelocities(ctx0)

    def perturbed(tangent: np.ndarray) -> np.ndarray:
        qdot = plant.MapVelocityToQDot(ctx0, tangent[:nv])
        return np.concatenate([x0[:nq] + qdot, x0[nq:] + tangent[nv:]])

    x1 = step(x0)
    ctx1 = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx1, x1)

    def tangent_difference(x: np.ndarray) -> np.ndarray:
        dtheta = plant.MapQDotToVelocity(ctx1, x[:nq] - x1[:nq])
        return np.concatenate([dtheta, x[nq:] - x1[nq:]])

    columns = []
    for j in range(basis.shape[1]):
        h = h_q if j < r_q else h_v
        plus = tangent_difference(step(perturbed(h * basis[:, j])))
        minus = tangent_difference(step(perturbed(-h * basis[:, j])))
        columns.append((plus - minus) / (2.0 * h))
    return np.column_stack(columns)


def _constraint_leak(J_c: np.ndarray, D: np.ndarray) -> float:
    """Relative norm of the part of the tangent response ``D`` that violates the constraints."""
    if not J_c.shape[0]:
        return 0.0
    nv = J_c.shape[1]
    leak_q = np.linalg.norm(J_c @ D[:nv]) / max(np.linalg.norm(D[:nv]), 1e-300)
    leak_v = np.linalg.norm(J_c @ D[nv:]) / max(np.linalg.norm(D[nv:]), 1e-300)
    # J_c has units of lever arms (~1 m); compare with its norm.
    return float(max(leak_q, leak_v) / np.linalg.norm(J_c, 2))


def linearize_step(
    built: ScooterDiagram,
    context,
    *,
    eps_position: float = 1e-4,
    eps_velocity: float = 1e-3,
) -> Linearization:
    """Central-difference Jacobian of one diagram step about the state of ``context``.

    ``eps_position`` [m or rad] and ``eps_velocity`` [m/s or rad/s] are the perturbation sizes
    along unit tangent directions. SAP solves each step to a relative tolerance, not exactly,
    so much smaller perturbations drown in its residual (at 1e-7 / 1e-6 the anatomical map
    comes out as the identity); the frequencies and damping ratios of the anatomical cruise
    agree to 3 digits from 1e-5 / 1e-4 to 3e-4 / 3e-3. See the :mod:`scooter_drake.modes`
    docstring for the reduction (neutral x, cyclic wheel angles removed; perturbations inside
    the hand-constraint null space).
    """
    plant = built.plant
    step = _StepMap(built, context)
    x0 = np.array(step.context.get_discrete_state(0).value(), copy=True)
    ctx0 = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx0, x0)
    J_c = _hand_constraint_jacobian(built, ctx0)
    basis, r_q, removed = _reduced_basis(plant, ctx0, J_c)
    D = _tangent_response(step, ctx0, basis, r_q, eps_position, eps_velocity)
    rider_terms, rider_com_jacobian = _rider_relative_terms(built, ctx0)
    return Linearization(
        A=basis.T @ D,
        basis=basis,
        time_step_s=step.dt,
        velocity_names=list(plant.GetVelocityNames(add_model_instance_prefix=False)),
        mass_matrix=plant.CalcMassMatrix(ctx0),
        body_jacobians=_body_terms(built, ctx0),
        rider_terms=rider_terms,
        rider_com_jacobian=rider_com_jacobian,
        constraint_leak=_constraint_leak(J_c, D),
        removed=removed,
        steps=step.steps,
    )


def _context_from_saved(built: ScooterDiagram, saved):
    context = built.diagram.CreateDefaultContext()
    if len(saved.discrete_state) != context.num_discrete_state_groups():
        raise ValueError("saved state does not match this diagram's discrete state groups")
    context.SetTime(saved.time_s)
    for i, values in enumerate(saved.discrete_state):
        context.get_mutable_discrete_state(i).SetFromVector(values)
    return context


def _below_motor_cutoff(built: ScooterDiagram, context, margin_radps: float) -> float:
    """Scale every velocity so the front wheel turns ``margin_radps`` below the motor cut-off.

    Without driving resistances the cruise settles onto the motor's cut-off speed from below,
    i.e. onto the kink between the torque fade and the zero-torque branch, where the step map
    is not differentiable (central differences would average the two slopes, by an amount that
    depends on the perturbation size). Moving the point a hair below the kink (1e-2 rad/s is
    0.004 km/h) makes the differences see the engaged fade branch, the side the cruise lives on.
    Returns the applied scale factor (1.0 when the wheel is already far enough below).
    """
    plant = built.plant
    omega_cut = built.config.powertrain.cutoff_wheel_speed_radps
    plant_context = plant.GetMyMutableContextFromRoot(context)
    v = plant.GetVelocities(plant_context)
    i = plant.GetJointByName("front_wheel_spin").velocity_start()
    if not (0.0 < omega_cut - margin_radps < v[i] < omega_cut + margin_radps):
        return 1.0
    scale = (omega_cut - margin_radps) / v[i]
    plant.SetVelocities(plant_context, scale * v)
    return float(scale)


def cruise_linearization(
    config: SimulationConfig, saved=None, *, motor_margin_radps: float = 1e-2, **kwargs
) -> Linearization:
    """:func:`linearize_step` about the saved cruise (``simulate.cruise_state(config)``).

    ``motor_margin_radps``: see :func:`_below_motor_cutoff` (0 to linearise at the saved state
    as it is). ``kwargs`` go to :func:`linearize_step`. The step is that of ``config`` with the
    rider's static term S evaluated at every step (``numerics.static_term_period_s = 0``): a
    held S is a sampled state of its own, not part of the plant's step map (at the cruise the
    two agree to 0.03 % in the peaks, docs/results/benchmarks.md). A ``saved`` state must come
    from that config too.
    """
    from scooter_drake.simulate import cruise_state

    config = copy.deepcopy(config)
    config.numerics.static_term_period_s = 0.0
    saved = cruise_state(config) if saved is None else saved
    built = MakeScooterDiagram(config)
    context = _context_from_saved(built, saved)
    if motor_margin_radps > 0.0:
        _below_motor_cutoff(built, context, motor_margin_radps)
    return linearize_step(built, context, **kwargs)
