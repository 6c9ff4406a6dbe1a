"""Linearised modes of the scooter and rider about steady cruise, and the a_x spectrum.

Drake's ``Linearize`` cannot reach through the Python LeafSystems of the diagram (the tyres, the
rider's static term) with AutoDiff, so the linearisation here is a finite-difference Jacobian of
the discrete step map of the whole diagram,

    x_{k+1} = f(x_k),   x = [q; v] of the plant (the only discrete state of the diagram),

taken by stepping a :class:`~pydrake.systems.analysis.Simulator` by one plant time step from
perturbed plant states (central differences, every other system evaluated as in a simulation:
tyres, powertrain, driver, joint controller, SAP with contact and constraints).

Coordinates. Perturbations live in the tangent space ``[dtheta; dv]`` (size 2 nv): positions are
perturbed through ``q + N(q) dtheta`` (``MapVelocityToQDot``, so the trunk's quaternion stays on
its unit sphere to first order) and the result is mapped back with ``MapQDotToVelocity``.

Neutral and cyclic coordinates. Nothing in the model depends on where the scooter is along the
road, nor on the wheel rotation angles (the tyre force acts below the hub whatever the angle), so
the position directions "everything translates along x" (deck x and, with the anatomical rider,
the trunk's world x together) and "a wheel turns" are mapped exactly onto themselves: eigenvalue
z = 1. They are *removed* (quotient of the map by that invariant subspace) instead of being
carried as numerically noisy zero eigenvalues. Their velocities (forward speed, wheel spin rates)
are kept: the tyres and the powertrain act on them.

Hand loops. Each hand is held on the handlebar by two ball constraints (12 equations, rank 10).
A perturbation that violates them is not a motion of the rider: SAP's near-rigid regularisation
answers it with a constraint impulse that removes the violation within about a step, i.e. a very
fast, non-physical mode, and the impulse is large and nonlinear in the perturbation. So the
perturbations are taken *inside* the constraint-respecting subspace, position and velocity
directions in the null space of the constraint Jacobian J_c (``J_c dtheta = 0``,
``J_c dv = 0``), and the step map is restricted to it. That subspace is invariant to first order
(the dynamics keep satisfied constraints satisfied); :attr:`Linearization.constraint_leak`
reports how much of a step's response leaves it (relative; 8e-5 at the anatomical cruise).
Foot-deck contact is compliant point contact and stays in the model as it is (no constraint).

Eigenvalues. Discrete eigenvalues z of the reduced map become continuous ones
``s = ln(z) / dt``; frequency ``f = |Im s| / 2 pi``, damping ratio ``zeta = -Re s / |s|``.
Participation: kinetic-energy share of each generalized velocity in the mode,
``M_ii |phi_i|^2 / sum_j M_jj |phi_j|^2`` with ``phi`` the velocity part of the eigenvector
(left and right joints of the rider summed); the in-plane share is the share of the bodies'
kinetic energy in x, z translation and pitch rotation; the rider share is the kinetic energy
of the rider's motion relative to the deck over that plus the scooter's; the sway ratio is the part
of the rider's relative kinetic energy carried by its centre of mass moving fore-aft on the deck.
The rider's fore-aft sway mode is the oscillation of the rider on the scooter (rider share
>= 0.5, damping ratio < 0.5) with the largest sway ratio. The lumped rider is welded to the deck
and has none: its fore-aft swing is the deck pitch mode, which carries it rigidly.

Public API: :func:`linearize_step`, :func:`discrete_to_continuous`, :func:`modal_parameters`,
:func:`modes_table`, :func:`cruise_linearization`, :func:`cruise_modes`, :func:`sway_mode`,
:func:`dominant_frequency`, :func:`braking_ax_frequency`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from scooter_drake.config import SimulationConfig
from scooter_drake.diagram import MakeScooterDiagram, ScooterDiagram

__all__ = [
    "Linearization",
    "linearize_step",
    "discrete_to_continuous",
    "modal_parameters",
    "modes_table",
    "cruise_linearization",
    "cruise_modes",
    "sway_mode",
    "dominant_frequency",
    "braking_ax_frequency",
]

MODE_COLUMNS = (
    "frequency_Hz",
    "damping_ratio",
    "dominant_dofs",
    "in_plane_share",
    "rider_share",
    "sway_ratio",
    "label",
)


# ---------------------------------------------------------------------------------------------
# Eigenvalue conversion
# ---------------------------------------------------------------------------------------------


def discrete_to_continuous(z, time_step_s: float) -> np.ndarray:
    """Continuous eigenvalues ``s = ln(z) / dt`` (principal branch) of discrete ones ``z``."""
    z = np.asarray(z, dtype=complex)
    if not time_step_s > 0.0:
        raise ValueError(f"time_step_s = {time_step_s}: must be > 0")
    with np.errstate(divide="ignore"):
        return np.log(z) / time_step_s


def modal_parameters(s) -> tuple[np.ndarray, np.ndarray]:
    """Frequency [Hz] ``|Im s| / 2 pi`` and damping ratio ``-Re s / |s|`` of eigenvalues ``s``."""
    s = np.asarray(s, dtype=complex)
    frequency = np.abs(s.imag) / (2.0 * math.pi)
    magnitude = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(magnitude > 0.0, -s.real / magnitude, np.nan)
    return frequency, damping


# ---------------------------------------------------------------------------------------------
# The step map and its finite-difference Jacobian
# ---------------------------------------------------------------------------------------------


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
    """Finite-difference linearisation of the step map, reduced as the module docstring says.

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
    agree to 3 digits from 1e-5 / 1e-4 to 3e-4 / 3e-3. See the module docstring for the
    reduction (neutral x, cyclic wheel angles removed; perturbations inside the hand-constraint
    null space).
    """
    plant = built.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    step = _StepMap(built, context)
    x0 = np.array(step.context.get_discrete_state(0).value(), copy=True)
    ctx0 = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx0, x0)

    # Constraint subspace and neutral directions.
    J_c = _hand_constraint_jacobian(built, ctx0)
    N_c, _ = _null_space(J_c, nv)
    neutral = [_uniform_x_translation(plant, ctx0)]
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
        h = eps_position if j < r_q else eps_velocity
        plus = tangent_difference(step(perturbed(h * basis[:, j])))
        minus = tangent_difference(step(perturbed(-h * basis[:, j])))
        columns.append((plus - minus) / (2.0 * h))
    D = np.column_stack(columns)  # full tangent response per reduced input direction
    A = basis.T @ D
    if J_c.shape[0]:
        leak_q = np.linalg.norm(J_c @ D[:nv]) / max(np.linalg.norm(D[:nv]), 1e-300)
        leak_v = np.linalg.norm(J_c @ D[nv:]) / max(np.linalg.norm(D[nv:]), 1e-300)
        # J_c has units of lever arms (~1 m); compare with its norm.
        leak = float(max(leak_q, leak_v) / np.linalg.norm(J_c, 2))
    else:
        leak = 0.0
    rider_terms, rider_com_jacobian = _rider_relative_terms(built, ctx0)
    return Linearization(
        A=A,
        basis=basis,
        time_step_s=step.dt,
        velocity_names=list(plant.GetVelocityNames(add_model_instance_prefix=False)),
        mass_matrix=plant.CalcMassMatrix(ctx0),
        body_jacobians=_body_terms(built, ctx0),
        rider_terms=rider_terms,
        rider_com_jacobian=rider_com_jacobian,
        constraint_leak=leak,
        removed=removed,
        steps=step.steps,
    )


# ---------------------------------------------------------------------------------------------
# Modes
# ---------------------------------------------------------------------------------------------


def _dof_label(name: str) -> str:
    """Velocity name without the _w / _v suffix and with left/right merged."""
    for suffix in ("_w", "_v"):
        if name.endswith(suffix) and not name.startswith("trunk_"):
            name = name[: -len(suffix)]
    for side in ("right_", "left_"):
        if name.startswith(side):
            return name[len(side) :] + " (L+R)"
    return name


def _participation(lin: Linearization, phi_v: np.ndarray) -> dict:
    energy = np.real(np.diag(lin.mass_matrix)) * np.abs(phi_v) ** 2
    total = energy.sum()
    shares: dict[str, float] = {}
    for name, e in zip(lin.velocity_names, energy, strict=True):
        label = _dof_label(name)
        shares[label] = shares.get(label, 0.0) + float(e / total)
    return dict(sorted(shares.items(), key=lambda item: -item[1]))


def _in_plane_share(lin: Linearization, phi_v: np.ndarray) -> float:
    in_plane = total = 0.0
    for mass, I_W, J, _ in lin.body_jacobians:
        V = J @ phi_v
        w, v = V[:3], V[3:]
        rot = float(np.real(np.conj(w) @ I_W @ w))
        total += mass * float(np.sum(np.abs(v) ** 2)) + rot
        in_plane += mass * float(abs(v[0]) ** 2 + abs(v[2]) ** 2) + I_W[1, 1] * abs(w[1]) ** 2
    return in_plane / total if total > 0 else float("nan")


def _energy(mass, inertia, J, phi_v) -> float:
    V = J @ phi_v
    w, v = V[:3], V[3:]
    return mass * float(np.sum(np.abs(v) ** 2)) + float(np.real(np.conj(w) @ inertia @ w))


def _rider_shares(lin: Linearization, phi_v: np.ndarray) -> tuple[float, float]:
    """(rider share, sway ratio) of a mode; both 0 for the welded lumped rider.

    rider share: kinetic energy of the rider's motion relative to the deck (deck frame) over
    that plus the scooter's kinetic energy. sway ratio: the part of the rider's relative
    kinetic energy carried by its centre of mass moving fore-aft on the deck,
    ``m |v_com,x|^2 / sum_i (m_i |v_i|^2 + w_i^T I_i w_i)`` (in [0, 1]).
    """
    if lin.rider_com_jacobian is None:
        return 0.0, 0.0
    relative = sum(_energy(m, inertia, J, phi_v) for m, inertia, J in lin.rider_terms)
    scooter = sum(
        _energy(m, inertia, J, phi_v)
        for m, inertia, J, is_rider in lin.body_jacobians
        if not is_rider
    )
    mass = sum(m for m, _, _ in lin.rider_terms)
    com_x = mass * abs(lin.rider_com_jacobian[0] @ phi_v) ** 2
    return float(relative / (relative + scooter)), float(com_x / relative)


def _format_shares(shares: dict, count: int = 4, minimum: float = 0.05) -> str:
    top = [(k, v) for k, v in shares.items() if v >= minimum][:count] or list(shares.items())[:1]
    return ", ".join(f"{k} {100 * v:.0f}%" for k, v in top)


def _label(shares: dict, rider_share: float, has_rider_dofs: bool) -> str:
    """Whole-vehicle modes (the rider moves with the scooter) are named bounce or pitch on the
    tyres; rider modes by their leading DoF."""
    if not has_rider_dofs or rider_share < 0.5:
        vertical = shares.get("deck_z", 0.0) + shares.get("trunk_vz", 0.0)
        pitch = sum(shares.get(k, 0.0) for k in ("deck_pitch", "deck_x", "trunk_wy", "trunk_vx"))
        kind = "bounce" if vertical >= pitch else "pitch"
        who = "scooter + rider" if has_rider_dofs else "deck + rigid rider"
        return f"{who} {kind} (tyres)"
    return "rider: " + next(iter(shares))


def modes_table(
    lin: Linearization,
    *,
    max_frequency_hz: float = 30.0,
    in_plane_only: bool = True,
    min_in_plane_share: float = 0.5,
) -> pd.DataFrame:
    """One row per oscillatory mode below ``max_frequency_hz``, sorted by frequency.

    Columns: frequency_Hz, damping_ratio, dominant_dofs (kinetic-energy shares, text),
    in_plane_share, sway_ratio, label; ``attrs['shares']`` holds each mode's full share dict
    and ``attrs['sway_index']`` the row of the rider's fore-aft sway mode (None without one).
    """
    z, vectors = np.linalg.eig(lin.A)
    s = discrete_to_continuous(z, lin.time_step_s)
    frequency, damping = modal_parameters(s)
    nv = lin.mass_matrix.shape[0]
    rows, all_shares = [], []
    for i in np.argsort(frequency):
        if not (s[i].imag > 0.0 and frequency[i] < max_frequency_hz):
            continue
        phi_v = (lin.basis @ vectors[:, i])[nv:]
        in_plane = _in_plane_share(lin, phi_v)
        if in_plane_only and in_plane < min_in_plane_share:
            continue
        shares = _participation(lin, phi_v)
        rider_share, sway = _rider_shares(lin, phi_v)
        rows.append(
            {
                "frequency_Hz": float(frequency[i]),
                "damping_ratio": float(damping[i]),
                "dominant_dofs": _format_shares(shares),
                "in_plane_share": in_plane,
                "rider_share": rider_share,
                "sway_ratio": sway,
                "label": _label(shares, rider_share, lin.rider_com_jacobian is not None),
            }
        )
        all_shares.append(shares)
    table = pd.DataFrame(rows, columns=list(MODE_COLUMNS))
    # The rider's fore-aft sway: an oscillation of the rider on the scooter (rider share >= 0.5,
    # damping ratio < 0.5) whose relative motion is most a fore-aft CoM motion.
    sway_index = None
    candidates = (table["rider_share"] >= 0.5) & (table["damping_ratio"] < 0.5)
    if candidates.any():
        sway_index = int(table["sway_ratio"].where(candidates, -1.0).to_numpy().argmax())
        table.loc[sway_index, "label"] = "rider fore-aft sway"
    table.attrs["shares"] = all_shares
    table.attrs["sway_index"] = sway_index
    table.attrs["constraint_leak"] = lin.constraint_leak
    table.attrs["removed"] = lin.removed
    return table


def sway_mode(table: pd.DataFrame) -> pd.Series | None:
    """The rider's fore-aft sway mode of a :func:`modes_table` (None for the lumped rider)."""
    index = table.attrs.get("sway_index")
    return None if index is None else table.iloc[index]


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
    as it is). ``kwargs`` go to :func:`linearize_step`.
    """
    from scooter_drake.simulate import cruise_state

    saved = cruise_state(config) if saved is None else saved
    built = MakeScooterDiagram(config)
    context = _context_from_saved(built, saved)
    if motor_margin_radps > 0.0:
        _below_motor_cutoff(built, context, motor_margin_radps)
    return linearize_step(built, context, **kwargs)


def cruise_modes(
    config: SimulationConfig | None = None,
    *,
    saved=None,
    max_frequency_hz: float = 30.0,
    in_plane_only: bool = True,
) -> pd.DataFrame:
    """In-plane oscillatory modes below ``max_frequency_hz`` about steady cruise (25 km/h).

    ``saved``: a cruise state of ``config`` (``simulate.cruise_state``) to skip re-simulating it.
    See :func:`modes_table` for the columns.
    """
    config = config or SimulationConfig()
    lin = cruise_linearization(config, saved)
    return modes_table(lin, max_frequency_hz=max_frequency_hz, in_plane_only=in_plane_only)


# ---------------------------------------------------------------------------------------------
# Spectrum of a measured or simulated signal
# ---------------------------------------------------------------------------------------------


def dominant_frequency(
    signal,
    fs: float,
    *,
    f_min: float = 1.0,
    f_max: float | None = None,
    pad: int = 16,
) -> float:
    """Frequency [Hz] of the largest spectral peak of ``signal`` sampled at ``fs`` [Hz].

    The signal is linearly detrended and Hann-windowed, then its FFT zero-padded ``pad`` times
    (a record T long resolves about 1/T; the padding and a parabolic fit of the log-magnitude
    around the peak bin locate the peak to a fraction of that). Only ``[f_min, f_max]`` is
    searched (default up to Nyquist).
    """
    from scipy.signal import detrend

    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or x.size < 8:
        raise ValueError(f"signal must be 1-D with at least 8 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or inf")
    if not fs > 0.0:
        raise ValueError(f"fs = {fs}: must be > 0")
    x = detrend(x) * np.hanning(x.size)
    n = pad * x.size
    spectrum = np.abs(np.fft.rfft(x, n))
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    f_max = 0.5 * fs if f_max is None else f_max
    band = np.flatnonzero((freqs >= f_min) & (freqs <= f_max))
    if band.size < 3:
        raise ValueError(f"band [{f_min}, {f_max}] Hz holds fewer than 3 frequency bins")
    k = int(band[np.argmax(spectrum[band])])
    if 0 < k < spectrum.size - 1:
        a, b, c = np.log(spectrum[k - 1 : k + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom != 0 else 0.0
        return float(freqs[k] + shift * (freqs[1] - freqs[0]))
    return float(freqs[k])


def braking_ax_frequency(
    frame: pd.DataFrame,
    t_brake_s: float | None = None,
    *,
    window_s: tuple[float, float] = (0.3, 2.0),
    column: str = "ax_deck_mps2",
    **kwargs,
) -> float:
    """:func:`dominant_frequency` of ``column`` over ``[t_b + window_s[0], t_b + window_s[1]]``."""
    t_b = frame.attrs.get("t_brake_s") if t_brake_s is None else t_brake_s
    if t_b is None:
        raise ValueError("braking instant unknown: pass t_brake_s")
    t = frame["time_s"].to_numpy()
    keep = (t >= t_b + window_s[0]) & (t <= t_b + window_s[1])
    if keep.sum() < 8:
        raise ValueError(f"window {window_s} s after t_b = {t_b} s holds fewer than 8 samples")
    fs = 1.0 / float(np.median(np.diff(t[keep])))
    return dominant_frequency(frame[column].to_numpy()[keep], fs, **kwargs)
