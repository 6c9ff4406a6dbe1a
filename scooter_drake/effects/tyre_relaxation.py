"""Longitudinal tyre relaxation: the slip the force sees lags the kinematic slip.

A tyre builds up its force by deforming its carcass over a rolled distance, the relaxation
length sigma (Pacejka, Tire and Vehicle Dynamics, 2005, section 7.2, Eq. 7.12: the first-order
model sigma d kappa'/dt + |V| kappa' = |V| kappa, F = F_ss(kappa', Fz)); for small tyres sigma
is a few cm to 0.2 m. At V = 7 m/s and sigma = 0.1 m the time constant sigma / V is 14 ms: it
softens the onset of braking and speeds the wheel's spin-down and lock.

Slip lag, not force lag: lagging the force itself, dF/dt = (|V| / sigma) (F_ss - F), also lags
the friction's dependence on the normal load, which a sliding tyre does not have; with the rear
wheel locked at sigma = 0.2 m that self-excites the deck's pitch-bounce mode (brake hop: rear
Fz swinging 0-560 N at 7 Hz for the whole stop, found while building this). The slip lag keeps
Fz instantaneous and equals the force lag for small slip (F = C_kappa kappa').

Why a tyre step of its own. The base tyre system (``systems/tyre.py``) is not to be edited, and
an *explicit* lag outside it is unstable: the lag with the wheel's inertia is an oscillator of
omega_n^2 = C_kappa r^2 / (sigma J) (about 500 rad/s at sigma = 0.05 m), and stepping lag and
wheel explicitly is unstable at this step whenever dt C_kappa r^2 / J > |V| (45 m/s here), i.e.
always. So this effect takes the wheels' step over: per wheel and plant step it solves the wheel
spin with backward Euler exactly as ``tyre.solve_wheel_spin`` does (drive torque, Coulomb brake
friction, tyre force all at the end of the step) with the lagged slip at the end of the step,
kappa'_(k+1) = e kappa'_k + (1 - e) kappa_(k+1), e = exp(-h max(|V|, V_low) / sigma) (exact for a
constant kappa over the step). That is the Magic Formula of an affine function of kappa, so the
same solver runs on the formula with B scaled by 1 - e and the horizontal shift
S_H' = (S_H + e kappa'_k) / (1 - e). It then applies, as spatial forces, the difference to what the
base tyre system applies: (F - Fx_base) at the contact point on the tyre body, and
(T_brake - T_brake_base) on the tyre body with its reaction on the deck (a brake torque acts
between the two). The plant so sees exactly this relaxed tyre; Fz, the contact point and the
radius are the base tyre's (Fz read from its ``tyre_forces``).

V_low: below the tyre's low-speed regularisation speed (about 2.5 m/s) the time constant is
held at sigma / V_low (MF-Tyre's transient model likewise damps the low-speed end); otherwise
the lagged slip would freeze as the scooter stops.

LIMITATION: the logged ``fx_*``, ``slip_*`` columns come from the base tyre system's
``tyre_forces`` port, which still computes its own (now overridden) step: with this effect
they are the force the tyre would have *without* relaxation at the current state, not the force
applied. The applied values are this system's ``tyre_forces`` output (same layout; slip is the
kinematic slip), stored as ``systems['tyre_relaxation']``; logging them in the DataFrame needs a
framework hook (see the effect library report). Measured runs have no tyre-force channel, so the
diagnosis' signals (a_x, wheel speeds, gyros) are right.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal, slip_ratio
from scooter_drake.systems.tyre import (
    BRAKE,
    FX,
    FZ,
    TYRE_FORCE_FIELDS,
    hub_kinematics,
    solve_wheel_spin,
    spatial_force_list_value,
    tyre_spatial_force,
)

# Per wheel in the cache entry: the applied TYRE_FORCE_FIELDS, then these.
_RADIUS, _BASE_FX, _BASE_BRAKE = range(len(TYRE_FORCE_FIELDS), len(TYRE_FORCE_FIELDS) + 3)


class _LaggedSlipTyre:
    """The Magic Formula at the lagged slip (1 - e) kappa + e kappa'_k, written as the formula
    of kappa with B scaled by 1 - e and S_H' = (S_H + e kappa'_k) / (1 - e), for the solver."""

    def __init__(self, tyre: MagicFormulaLongitudinal, keep: float, lagged_slip: float):
        self._tyre = tyre
        self._new = 1.0 - keep
        self._carried = keep * lagged_slip
        self.VXLOW = tyre.VXLOW

    def coefficients(self, fz):
        b, c, d, e, e4, sh, sv = self._tyre.coefficients(fz)
        return b * self._new, c, d, e, e4, (sh + self._carried) / self._new, sv

    def peak_fx_bound(self, fz):
        return self._tyre.peak_fx_bound(fz)


def relaxation_factor(speed_mps: float, sigma_m: float, step_s: float, low_mps: float) -> float:
    """e = exp(-h max(|V|, V_low) / sigma): the share of the old lagged slip kept over a step."""
    return math.exp(-step_s * max(abs(speed_mps), low_mps) / sigma_m)


class RelaxedTyres(LeafSystem):
    """Relaxed longitudinal force and the wheels' implicit step; corrections to the base tyres.

    Inputs: ``plant_state`` [q; v], ``wheel_torque_commands`` (powertrain), ``base_tyre_forces``
    (the base tyre system's ``tyre_forces``). Discrete state: the lagged slip kappa' per wheel.
    Outputs: ``spatial_forces`` (corrections, see the module docstring), ``tyre_forces``
    (the applied fx, fz, slip, omega_abs, brake torque per wheel, TYRE_FORCE_FIELDS layout).
    """

    def __init__(self, *, tyre, wheels, deck, sigma_m, time_step, low_speed_mps, deck_body):
        super().__init__()
        self.set_name("tyre_relaxation")
        self._tyre = tyre
        self._wheels = tuple(wheels)
        self._deck = deck
        self._sigma = float(sigma_m)
        self._h = float(time_step)
        self._low = float(low_speed_mps)
        self._deck_body = deck_body
        n = len(self._wheels)
        fields = len(TYRE_FORCE_FIELDS)
        self._state_port = self.DeclareVectorInputPort(
            "plant_state", deck.num_positions + deck.num_velocities
        )
        self._command_port = self.DeclareVectorInputPort("wheel_torque_commands", 2 * n)
        self._base_port = self.DeclareVectorInputPort("base_tyre_forces", fields * n)
        self._slip_state = self.DeclareDiscreteState(n)
        self._cache = self.DeclareCacheEntry(
            "relaxed step",  # per wheel: TYRE_FORCE_FIELDS, contact radius, base fx, base brake
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros((n, fields + 3))),
                calc=self._calc_step,
            ),
            {self.all_sources_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "spatial_forces", spatial_force_list_value, self._calc_forces, {self._cache.ticket()}
        )
        self.DeclareVectorOutputPort(
            "tyre_forces", fields * n, self._calc_tyre_forces, {self._cache.ticket()}
        )

    def _hub(self, state, wheel):
        """(hub forward speed [m/s], rolling radius [m], pitch rate [rad/s]) from [q; v]."""
        hub = hub_kinematics(state, self._deck, wheel, self._tyre.UNLOADED_RADIUS)
        return hub.forward_speed_mps, hub.radius_m, hub.pitch_rate_radps

    def _calc_step(self, context, value):
        state = self._state_port.Eval(context).tolist()
        commands = self._command_port.Eval(context).tolist()
        base = self._base_port.Eval(context).tolist()
        lagged = context.get_discrete_state(self._slip_state).value()
        nq = self._deck.num_positions
        fields = len(TYRE_FORCE_FIELDS)
        out = value.get_mutable_value()
        for i, wheel in enumerate(self._wheels):
            hub_vx, radius, pitch_rate = self._hub(state, wheel)
            fz = base[fields * i + FZ]
            keep = relaxation_factor(hub_vx, self._sigma, self._h, self._low)
            step = solve_wheel_spin(
                _LaggedSlipTyre(self._tyre, keep, float(lagged[i])),
                omega_rel=state[nq + wheel.index_spin],
                pitch_rate=pitch_rate,
                forward_speed=hub_vx,
                fz=fz,
                rolling_radius=radius,
                lever_arm=radius,
                spin_inertia=wheel.spin_inertia_kgm2,
                time_step=self._h,
                drive_torque=commands[2 * i],
                brake_capacity=commands[2 * i + 1],
                low_speed_mps=self._low,
            )
            fx = step.fx
            if not math.isfinite(fx):
                raise RuntimeError(
                    f"{wheel.name} tyre relaxation: force diverged at t = "
                    f"{context.get_time():.4f} s (fx = {fx} N, fz = {fz} N)"
                )
            out[i] = (
                fx,
                fz,
                step.slip,
                step.omega_rel_next + pitch_rate,
                step.brake_torque,
                radius,
                base[fields * i + FX],
                base[fields * i + BRAKE],
            )

    def _update(self, context, discrete_state):
        """kappa'_(k+1) = e kappa'_k + (1 - e) kappa, kappa the kinematic slip of the plant
        state this update sees. Drake (1.51) updates the MultibodyPlant first: during the
        discrete update at t_k its state output already reads x_(k+1) (tests/test_effects.py
        checks it on the rider's delay line), so kappa is the end-of-step slip, the one the
        step's force was solved for (predicted there). Were the plant's state read at x_k, this
        would be the start-of-step slip: first-order accurate, still stable (the force of each
        step is solved implicitly in the output)."""
        state = self._state_port.Eval(context).tolist()
        lagged = context.get_discrete_state(self._slip_state).value()
        nq = self._deck.num_positions
        updated = np.empty(len(self._wheels))
        for i, wheel in enumerate(self._wheels):
            hub_vx, radius, pitch_rate = self._hub(state, wheel)
            spin_speed = (state[nq + wheel.index_spin] + pitch_rate) * radius
            kinematic = slip_ratio(spin_speed, hub_vx, self._low)
            keep = relaxation_factor(hub_vx, self._sigma, self._h, self._low)
            updated[i] = keep * float(lagged[i]) + (1.0 - keep) * kinematic
        discrete_state.get_mutable_vector(self._slip_state).SetFromVector(updated)

    def _calc_forces(self, context, output):
        result = self._cache.Eval(context)
        state = self._state_port.Eval(context)
        pitch = state[self._deck.pitch]
        forces = []
        for i, wheel in enumerate(self._wheels):
            fx, radius, base_fx = result[i, FX], result[i, _RADIUS], result[i, _BASE_FX]
            torque = result[i, BRAKE] - result[i, _BASE_BRAKE]  # brake correction (+ forward)
            angle = pitch + state[wheel.index_spin]
            on_tyre = tyre_spatial_force(wheel, angle, radius, fx - base_fx, 0.0, torque)
            on_deck = ExternallyAppliedSpatialForce()
            on_deck.body_index = self._deck_body
            on_deck.p_BoBq_B = np.zeros(3)
            on_deck.F_Bq_W = SpatialForce(np.array([0.0, -torque, 0.0]), np.zeros(3))
            forces += [on_tyre, on_deck]
        output.set_value(forces)

    def _calc_tyre_forces(self, context, output: BasicVector):
        output.SetFromVector(self._cache.Eval(context)[:, : len(TYRE_FORCE_FIELDS)].ravel())


@register
class TyreRelaxation(Effect):
    name = "tyre_relaxation"
    # It changes the launch (the slip transient under the throttle: 0.25 m moves the front
    # wheel's speed there 0.6 rad/s, 30 x its noise; tests/test_effects.py), so it is fitted
    # on the record, through the braking (session 9; before, on the braking window alone).
    acts_before_onset = True
    fitted_through_braking = True
    description = "longitudinal tyre relaxation: the road force lags the slip over a rolled length"
    parameters = (
        EffectParameter(
            "sigma_m",
            "m",
            0.0,
            0.3,
            0.0,
            "longitudinal relaxation length",
            plausible=(0.01, 0.25),
            source="small tyres: a few cm to 0.2 m (Pacejka, Tire and Vehicle Dynamics, 2005, "
            "section 7.2)",
        ),
    )
    signals = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps", "pitch_deck_rad")

    def spatial_forces(self, build, values):
        if values["sigma_m"] == 0.0:
            return []
        layout = build.layout
        system = build.builder.AddSystem(
            RelaxedTyres(
                tyre=layout.tyre,
                wheels=layout.wheels,
                deck=layout.deck,
                sigma_m=values["sigma_m"],
                time_step=build.config.numerics.time_step_s,
                low_speed_mps=layout.low_speed_mps,
                deck_body=layout.deck_body_index,
            )
        )
        build.builder.Connect(
            build.plant.get_state_output_port(), system.GetInputPort("plant_state")
        )
        build.builder.Connect(
            build.systems["powertrain"].get_output_port(),
            system.GetInputPort("wheel_torque_commands"),
        )
        build.builder.Connect(
            build.tyre_forces_output_port(), system.GetInputPort("base_tyre_forces")
        )
        build.systems[self.name] = system
        return [system.GetOutputPort("spatial_forces")]
