"""Magic Formula tyre with a radial spring, and the backward-Euler wheel-spin step.

The tyre is the only place where the road acts on the scooter. Per wheel and per plant step it

1. reads the deck's planar state (x, z, pitch and their rates) and the wheel's relative spin from
   the plant state vector, and computes the hub position and velocity analytically (the deck
   moves in the x-z plane only, so this is exact and costs no plant kinematics call);
2. computes the vertical load from the hub height over the road with radial stiffness and damping
   (zero when the tyre leaves the road);
3. solves the wheel spin of the coming step with backward Euler, with the drive torque, the brake
   friction capacity and the Magic Formula force all evaluated at the *end-of-step* spin. An
   explicit tyre falls into a period-2 limit cycle when a small wheel locks (seen on a prototype
   of this model: the wheel flips between about -62 and -2 rad/s every step and the scooter never
   stops); the
   implicit step removes it, and the brake friction can hold the wheel exactly locked;
4. applies the tyre force at the contact point as an ExternallyAppliedSpatialForce, and the
   realised axle torque (drive + brake friction) through the plant's actuation input.

The Magic Formula itself (coefficients, property file, slip ratio) is
:mod:`scooter_drake.systems.magic_formula`.

Sign conventions: x forward, z up, y left; wheel spin positive when rolling forward; slip ratio
positive when driving, -1 for a locked wheel; Fx positive forward on the scooter.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from scooter_drake.systems import tyre_kernel
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal


@dataclasses.dataclass
class WheelStep:
    """Result of one implicit wheel step: end-of-step spin [rad/s] relative to the deck, brake
    friction torque actually applied [N m], slip ratio [-] and tyre force Fx [N]."""

    omega_rel_next: float
    brake_torque: float
    slip: float
    fx: float


def solve_wheel_spin(
    tyre: MagicFormulaLongitudinal,
    *,
    omega_rel: float,
    pitch_rate: float,
    forward_speed: float,
    fz: float,
    rolling_radius: float,
    lever_arm: float,
    spin_inertia: float,
    time_step: float,
    drive_torque: float,
    brake_capacity: float,
    low_speed_mps: float | None = None,
) -> WheelStep:
    """Backward-Euler step of the wheel spin with tyre force and brake friction at step end.

    Solves, for the end-of-step relative spin w (absolute spin Omega = w + pitch_rate),

        I (w - omega_rel) / dt = T_drive + T_brake - lever_arm * Fx(kappa(Omega r_e, V), Fz)

    where T_brake is Coulomb friction of capacity ``brake_capacity``: -capacity * sign(w) when the
    wheel turns, anything in [-capacity, capacity] when it is held (w = 0). A wheel the brake can
    hold stays exactly locked; brake friction never drives a wheel backwards. The deck's forward
    speed and pitch rate are held at their start-of-step values (the deck is 100x heavier).
    ``low_speed_mps`` is the slip regularisation speed (default: the tyre file's VXLOW; see
    :func:`implicit_low_speed`).

    Units: rad/s, m/s, N, m, kg m^2, s, N m.
    """
    if brake_capacity < 0.0:
        raise ValueError(f"brake_capacity = {brake_capacity!r} N m: must be >= 0")
    vx_low = tyre.VXLOW if low_speed_mps is None else low_speed_mps
    inertia_rate = spin_inertia / time_step
    if fz > 0.0:
        coefficients = tyre.coefficients(fz)
        bound = abs(drive_torque) + brake_capacity + lever_arm * tyre.peak_fx_bound(fz)
    else:
        coefficients = None
        bound = abs(drive_torque) + brake_capacity

    residual = _wheel_residual(
        coefficients,
        omega_rel=omega_rel,
        pitch_rate=pitch_rate,
        forward_speed=forward_speed,
        rolling_radius=rolling_radius,
        lever_arm=lever_arm,
        inertia_rate=inertia_rate,
        drive_torque=drive_torque,
        vx_low=vx_low,
    )
    reach = bound / inertia_rate + 1.0  # |w - w0| can be no larger than this
    if brake_capacity == 0.0:
        # No brake: one smooth root within reach of the current spin.
        brake = 0.0
        lo, hi = omega_rel - reach, omega_rel + reach
        slip0, fx0 = 0.0, 0.0
    else:
        g0, _, slip0, fx0 = residual(0.0)
        if abs(g0) <= brake_capacity:
            return WheelStep(0.0, g0, slip0, fx0)
        # Turning wheel: friction opposes the spin direction, which is the sign of -g0. The
        # root of h(w) = g(w) - brake lies on that side of 0, within reach of the current spin.
        direction = -1.0 if g0 > 0.0 else 1.0
        brake = -direction * brake_capacity
        far = omega_rel + direction * reach
        if direction * far <= 0.0:
            far = direction * reach
        lo, hi = (0.0, far) if direction > 0 else (far, 0.0)
    tolerance = 1e-7 * (1.0 + bound)  # N m; about 1e-8 rad/s of spin at dt = 2 ms
    w = min(max(omega_rel, lo), hi)
    w, slip, force = _safeguarded_newton(residual, w, lo, hi, brake, tolerance, slip0, fx0)
    return WheelStep(w, brake, slip, force)


def _wheel_residual(
    coefficients,
    *,
    omega_rel,
    pitch_rate,
    forward_speed,
    rolling_radius,
    lever_arm,
    inertia_rate,
    drive_torque,
    vx_low,
):
    """The residual g(w) of :func:`solve_wheel_spin` at end-of-step relative spin w, as a
    closure over the step's constants (it runs a few times per wheel per plant step)."""
    if coefficients is None:
        b = c = d = e = e4 = sh = sv = 0.0
    else:
        b, c, d, e, e4, sh, sv = coefficients
    atan, sin, cos = math.atan, math.sin, math.cos
    abs_v = abs(forward_speed)

    def residual(w: float) -> tuple[float, float, float, float]:
        """g(w) = I (w - w0)/dt - T_drive + arm Fx, its slope dg/dw, slip and Fx.

        The slip ratio (:func:`slip_ratio`) and the Magic Formula (:func:`fx_and_slope`) are
        written out here: this runs a few times per wheel per plant step.
        """
        spin_speed = (w + pitch_rate) * rolling_radius
        magnitude = abs(spin_speed)
        if magnitude >= abs_v and magnitude >= vx_low:
            slip = (spin_speed - forward_speed) / magnitude
            dslip = (
                rolling_radius
                * forward_speed
                * (1.0 if spin_speed > 0.0 else -1.0)
                / (spin_speed * spin_speed)
            )
        else:
            denominator = abs_v if abs_v > vx_low else vx_low
            slip = (spin_speed - forward_speed) / denominator
            dslip = rolling_radius / denominator
        if d == 0.0:
            force = slope_slip = 0.0
        else:
            kx = slip + sh
            ee = e * (1.0 - e4 * (1.0 if kx > 0.0 else -1.0)) if (e4 != 0.0 and kx != 0.0) else e
            if ee > 1.0:
                ee = 1.0
            bk = b * kx
            phi = bk - ee * (bk - atan(bk))
            angle = c * atan(phi)
            force = d * sin(angle) + sv
            slope_slip = (
                d * cos(angle) * c / (1.0 + phi * phi) * b * (1.0 - ee + ee / (1.0 + bk * bk))
            )
        g = inertia_rate * (w - omega_rel) - drive_torque + lever_arm * force
        return g, inertia_rate + lever_arm * slope_slip * dslip, slip, force

    return residual


def _safeguarded_newton(residual, w, lo, hi, brake, tolerance, slip, force):
    """Root of h(w) = g(w) - brake in [lo, hi]: Newton from ``w``, bisecting whenever a step
    leaves the bracket. Returns (w, slip, force) at the root."""
    for _ in range(50):
        g, slope, slip, force = residual(w)
        h = g - brake
        if abs(h) <= tolerance:
            break
        if h < 0.0:
            lo = w
        else:
            hi = w
        w_next = w - h / slope if slope > 0.0 else 0.5 * (lo + hi)
        if not (lo < w_next < hi):
            w_next = 0.5 * (lo + hi)
        if hi - lo < 1e-12:
            break
        w = w_next
    return w, slip, force


@dataclasses.dataclass(frozen=True)
class WheelGeometry:
    """Where a wheel sits in the plant: hub position in the deck frame D [m], its effective spin
    inertia [kg m^2], the tyre body's index, and the indices in the plant state [q; v]."""

    name: str
    hub_in_deck_x_m: float
    hub_in_deck_z_m: float
    spin_inertia_kgm2: float
    tyre_body_index: object  # pydrake BodyIndex
    index_spin: int  # position index of the wheel's spin joint


@dataclasses.dataclass(frozen=True)
class DeckIndices:
    """Position indices of the planar deck coordinates in the plant state, and nq, nv."""

    x: int
    z: int
    pitch: int
    num_positions: int
    num_velocities: int


# Per-wheel columns of the tyre step (the system's cache entry); the first five are the
# tyre_forces output, per wheel.
STEP_COLUMNS = (
    "fx_N",  # longitudinal road force on the tyre, + forward
    "fz_N",  # normal load of the radial spring
    "slip",  # slip ratio of the end-of-step spin, -1 locked
    "omega_abs_radps",  # absolute wheel spin rate at the end of the step
    "brake_torque_Nm",  # realised brake friction torque about the axle
    "axle_torque_Nm",  # drive + brake torque through the plant's actuation input
    "contact_radius_m",  # hub height over the road, capped at the unloaded radius
    "hub_x_m",  # hub from the deck origin along world x (the pitch rotates the deck offset)
    "hub_z_m",  # hub from the deck origin along world z
)
TYRE_FORCE_FIELDS = STEP_COLUMNS[:5]
FX, FZ, SLIP, OMEGA, BRAKE, AXLE, RADIUS, HUB_X, HUB_Z = range(len(STEP_COLUMNS))


@dataclasses.dataclass(frozen=True)
class HubKinematics:
    """A wheel hub's planar motion from the deck state (exact: the deck moves in x-z only)."""

    height_m: float  # hub height over the road
    offset_x_m: float  # hub from the deck origin along world x
    offset_z_m: float  # hub from the deck origin along world z
    forward_speed_mps: float  # hub velocity along x
    vertical_speed_mps: float  # hub velocity along z
    pitch_rate_radps: float  # deck pitch rate (the wheel spin is relative to the deck)
    radius_m: float  # rolling radius: the hub height, capped at the unloaded radius


def hub_kinematics(state, deck: DeckIndices, wheel: WheelGeometry, unloaded_radius_m: float):
    """:class:`HubKinematics` of ``wheel`` from the plant state ``state`` = [q; v].

    The hub sits at p_DH in the deck frame D, rotated about +y by the pitch:
    r = R_y(pitch) p_DH, v_hub = v_D + w x r with w = pitch_rate * y.
    """
    nq = deck.num_positions
    pitch, pitch_rate = state[deck.pitch], state[nq + deck.pitch]
    c, s = math.cos(pitch), math.sin(pitch)
    hx, hz = wheel.hub_in_deck_x_m, wheel.hub_in_deck_z_m
    r_x, r_z = c * hx + s * hz, -s * hx + c * hz
    height = state[deck.z] + r_z
    return HubKinematics(
        height_m=height,
        offset_x_m=r_x,
        offset_z_m=r_z,
        forward_speed_mps=state[nq + deck.x] + pitch_rate * r_z,
        vertical_speed_mps=state[nq + deck.z] - pitch_rate * r_x,
        pitch_rate_radps=pitch_rate,
        radius_m=min(height, unloaded_radius_m),
    )


def contact_point_in_tyre(angle_rad: float, radius_m: float) -> np.ndarray:
    """The contact point ``radius_m`` below the hub, in the tyre body's frame B, rotated about y
    by ``angle_rad`` = pitch + spin angle: p_BoBq_B = R_WB^T (0, 0, -radius), R_WB = R_y(angle)."""
    return np.array([math.sin(angle_rad) * radius_m, 0.0, -math.cos(angle_rad) * radius_m])


def tyre_spatial_force(
    wheel: WheelGeometry,
    angle_rad: float,
    radius_m: float,
    fx_N: float,
    fz_N: float,
    torque_Nm: float = 0.0,
) -> ExternallyAppliedSpatialForce:
    """Force (fx, 0, fz) at the contact point and moment (0, torque, 0) on the tyre body [world]."""
    force = ExternallyAppliedSpatialForce()
    force.body_index = wheel.tyre_body_index
    force.p_BoBq_B = contact_point_in_tyre(angle_rad, radius_m)
    force.F_Bq_W = SpatialForce(np.array([0.0, torque_Nm, 0.0]), np.array([fx_N, 0.0, fz_N]))
    return force


def spatial_force_list_value(forces=()):
    """An abstract value holding a list of ExternallyAppliedSpatialForce (an output's model)."""
    return Value[list[ExternallyAppliedSpatialForce]](list(forces))


class TyreSystem(LeafSystem):
    """The tyres of all wheels: Magic Formula Fx, radial spring Fz, implicit wheel-spin step.

    One system for all wheels, so one Python callback per plant step serves both tyres (a
    Python callback costs about 30 us a step here, as much as the plant's own step).

    Input ports
    -----------
    plant_state : the plant's full state [q; v] (size nq + nv).
    wheel_torque_commands : per wheel [drive_torque_Nm, brake_capacity_Nm] (size 2 n): motor
        torque about the axle, signed (+ drives forward), and the friction torque the brakes can
        apply, >= 0.

    Output ports
    ------------
    spatial_forces : one ExternallyAppliedSpatialForce per wheel on its tyre body, applied at the
        contact point, expressed in world (to the plant's applied_spatial_force input).
    axle_torques : realised torque on each wheel joint, drive + brake friction [N m] (to the
        plant's actuation input of the scooter, in wheel order).
    generalized_forces : the same road forces and axle torques as generalized forces (size nv,
        to the plant's applied generalized force input): the builder's default, one Python
        output a step instead of the two above (``numerics.tyre_implementation``). The contact
        force (fx, 0, fz) acts at the point (r_x, r_z - r) from the deck origin, whose velocity
        (vx + pitch_rate (r_z - r) - spin_rate r, vz - pitch_rate r_x) is linear in v: deck_x
        gets fx, deck_z fz, deck_pitch fx (r_z - r) - fz r_x, the spin joint -r fx plus the
        axle torque (the deck is planar, so this closed form is exact; tests/test_tyre.py
        checks it against Drake's Jacobian).
    tyre_forces : per wheel, TYRE_FORCE_FIELDS (size 5 n), for logging.

    The outputs at the start of a plant step are the forces of that whole step (the step uses the
    plant's time step). A non-finite state or force raises RuntimeError naming the time and the
    quantity, instead of letting NaN propagate into the plant.
    """

    def __init__(
        self,
        *,
        tyre: MagicFormulaLongitudinal,
        wheels: tuple[WheelGeometry, ...],
        deck: DeckIndices,
        time_step: float,
        low_speed_mps: float | None = None,
        compiled: bool = True,
    ):
        super().__init__()
        self.set_name("tyres")
        self._tyre = tyre
        self._low_speed = tyre.VXLOW if low_speed_mps is None else float(low_speed_mps)
        self._wheels = tuple(wheels)
        self._deck = deck
        self._time_step = float(time_step)
        n = len(self._wheels)
        self._state_port = self.DeclareVectorInputPort(
            "plant_state", deck.num_positions + deck.num_velocities
        )
        self._command_port = self.DeclareVectorInputPort("wheel_torque_commands", 2 * n)
        # compiled: the step is tyre_kernel.tyre_step (Numba); else the Python of _CalcStep
        self._kernel = tyre_kernel.pack(tyre, self._wheels, deck) if compiled else None
        self._scratch = np.zeros((n, len(STEP_COLUMNS)))
        self._cache = self.DeclareCacheEntry(
            "tyre step",  # per wheel, STEP_COLUMNS
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros((n, len(STEP_COLUMNS)))),
                calc=self._CalcStep if self._kernel is None else self._CalcStepCompiled,
            ),
            {self.all_input_ports_ticket()},
        )
        self._spatial_forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces",
            spatial_force_list_value,
            self._CalcSpatialForces,
            {self._cache.ticket()},
        )
        self._axle_torques_port = self.DeclareVectorOutputPort(
            "axle_torques", n, self._CalcAxleTorques, {self._cache.ticket()}
        )
        self._tyre_forces_port = self.DeclareVectorOutputPort(
            "tyre_forces", len(TYRE_FORCE_FIELDS) * n, self._CalcTyreForces, {self._cache.ticket()}
        )
        # Compiled, this output runs the step itself (one Python callback a plant step, not
        # the cache's and the output's); the logged tyre_forces still come from the cache.
        self._generalized_forces_port = self.DeclareVectorOutputPort(
            "generalized_forces",
            deck.num_velocities,
            self._CalcGeneralizedForces if compiled else self._CalcGeneralizedForcesFromStep,
            {self.all_input_ports_ticket() if compiled else self._cache.ticket()},
        )
        # Written in place every step (no per-step allocation). The deck and wheel joints are
        # the plant's first, so their velocity indices equal their position indices (as the
        # state reads of _CalcStep assume).
        self._tau = np.zeros(deck.num_velocities)

    def get_plant_state_input_port(self):
        return self._state_port

    def get_wheel_torque_commands_input_port(self):
        return self._command_port

    def get_spatial_forces_output_port(self):
        return self._spatial_forces_port

    def get_axle_torques_output_port(self):
        return self._axle_torques_port

    def get_tyre_forces_output_port(self):
        return self._tyre_forces_port

    def get_generalized_forces_output_port(self):
        return self._generalized_forces_port

    def _CalcStep(self, context, value):
        tyre = self._tyre
        state = self._state_port.Eval(context).tolist()
        commands = self._command_port.Eval(context).tolist()
        nq = self._deck.num_positions
        out = value.get_mutable_value()
        for i, wheel in enumerate(self._wheels):
            omega_rel = state[nq + wheel.index_spin]
            drive, capacity = commands[2 * i], commands[2 * i + 1]
            self._check_finite(context, wheel, state, omega_rel, drive, capacity)
            hub = hub_kinematics(state, self._deck, wheel, tyre.UNLOADED_RADIUS)
            deflection = tyre.UNLOADED_RADIUS - hub.height_m
            if deflection > 0.0:
                fz = tyre.VERTICAL_STIFFNESS * deflection - tyre.VERTICAL_DAMPING * (
                    hub.vertical_speed_mps
                )
                fz = max(fz, 0.0)
            else:
                fz = 0.0
            step = solve_wheel_spin(
                tyre,
                omega_rel=omega_rel,
                pitch_rate=hub.pitch_rate_radps,
                forward_speed=hub.forward_speed_mps,
                fz=fz,
                rolling_radius=hub.radius_m,
                lever_arm=hub.radius_m,
                spin_inertia=wheel.spin_inertia_kgm2,
                time_step=self._time_step,
                drive_torque=drive,
                brake_capacity=capacity,
                low_speed_mps=self._low_speed,
            )
            if not math.isfinite(step.fx) or fz > 1e5:
                raise RuntimeError(
                    f"{wheel.name} tyre: force diverged at t = {context.get_time():.4f} s "
                    f"(fx = {step.fx} N, fz = {fz} N, hub height = {hub.height_m} m)"
                )
            row = out[i]
            row[FX] = step.fx
            row[FZ] = fz
            row[SLIP] = step.slip
            row[OMEGA] = step.omega_rel_next + hub.pitch_rate_radps
            row[BRAKE] = step.brake_torque
            row[AXLE] = drive + step.brake_torque
            row[RADIUS] = hub.radius_m
            row[HUB_X] = hub.offset_x_m
            row[HUB_Z] = hub.offset_z_m

    def _check_finite(self, context, wheel, state, omega_rel, drive, capacity) -> None:
        deck, nq = self._deck, self._deck.num_positions
        z, pitch = state[deck.z], state[deck.pitch]
        vx, vz, pitch_rate = state[nq + deck.x], state[nq + deck.z], state[nq + deck.pitch]
        if not math.isfinite(z + pitch + vx + vz + pitch_rate + omega_rel + drive + capacity):
            raise RuntimeError(
                f"{wheel.name} tyre: non-finite input at t = {context.get_time():.4f} s "
                f"(deck z = {z} m, pitch = {pitch} rad, vx = {vx} m/s, vz = {vz} m/s, "
                f"pitch rate = {pitch_rate} rad/s, wheel spin = {omega_rel} rad/s, drive "
                f"torque = {drive} N m, brake capacity = {capacity} N m): diverged"
            )

    def _CalcSpatialForces(self, context, output):
        result = self._cache.Eval(context)
        state = self._state_port.Eval(context).tolist()
        pitch = state[self._deck.pitch]
        forces = []
        for i, wheel in enumerate(self._wheels):
            angle = pitch + state[wheel.index_spin]
            forces.append(
                tyre_spatial_force(wheel, angle, result[i, RADIUS], result[i, FX], result[i, FZ])
            )
        output.set_value(forces)

    def _CalcAxleTorques(self, context, output: BasicVector):
        output.SetFromVector(self._cache.Eval(context)[:, AXLE])

    def _CalcTyreForces(self, context, output: BasicVector):
        output.SetFromVector(self._cache.Eval(context)[:, : len(TYRE_FORCE_FIELDS)].ravel())

    def _CalcStepCompiled(self, context, value):
        self._compiled_step(context, value.get_mutable_value(), self._tau)

    def _compiled_step(self, context, out, tau) -> None:
        """tyre_kernel.tyre_step into ``out`` (STEP_COLUMNS per wheel) and ``tau``; a bad
        input or a diverged force raises as the Python step does, naming wheel and values."""
        k = self._kernel
        status = tyre_kernel.tyre_step(
            self._state_port.Eval(context), self._command_port.Eval(context), k["mf"],
            k["radial"], k["hubs"], k["spins"], k["deck"], self._time_step, self._low_speed,
            out, tau,
        )  # fmt: skip
        if status != tyre_kernel.OK:
            self._CalcStep(context, AbstractValue.Make(np.zeros_like(out)))  # raises, naming it
            raise RuntimeError(f"tyre step status {status} at t = {context.get_time():.4f} s")

    def _CalcGeneralizedForces(self, context, output: BasicVector):
        self._compiled_step(context, self._scratch, self._tau)
        output.SetFromVector(self._tau)

    def _CalcGeneralizedForcesFromStep(self, context, output: BasicVector):
        result = self._cache.Eval(context)
        deck, tau = self._deck, self._tau
        tau[:] = 0.0
        for i, wheel in enumerate(self._wheels):
            fx, fz, radius = result[i, FX], result[i, FZ], result[i, RADIUS]
            tau[deck.x] += fx
            tau[deck.z] += fz
            tau[deck.pitch] += fx * (result[i, HUB_Z] - radius) - fz * result[i, HUB_X]
            tau[wheel.index_spin] += result[i, AXLE] - radius * fx
        output.SetFromVector(tau)
