"""Rolling resistance of the tyres: a moment -Crr Fz r on each wheel, opposing its rolling.

The hysteresis of the rolling tyre shifts the road's normal force ahead of the contact centre by
e = Crr r (SAE J2452; Pacejka, Tire and Vehicle Dynamics, 2005, section 9.2.6): about the hub that
is the moment M_y = -Crr Fz r, which the model applies as a pure torque on the tyre body (a moment
from the road, exactly the shifted normal force). A force -Crr Fz at the contact point would be
wrong here: the contact point of a rolling wheel does not move, so it would do no work (the tyre
slip would cancel it). Fz is the tyre system's radial-spring load (logged fz_*), r the loaded
radius R0 - Fz / k_z of the same spring. With both wheels rolling, a coasting scooter decelerates
by Crr g m / m_roll (m_roll: mass plus wheel inertias / r^2, 2 % more here): 0.1 m/s^2 at
Crr = 0.01. Typical values: 0.005-0.01 for pneumatic kick-scooter tyres on asphalt, 0.02-0.03
for small solid tyres.

Near standstill the moment is scaled by clip(Omega r / V_S, -1, 1), Omega the tyre's absolute spin
(the tyre system's end-of-step value), V_S = 0.1 m/s: a Coulomb moment cannot be applied
explicitly at zero speed (it would chatter), and a locked wheel has none.
"""

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.systems.tyre import FZ, OMEGA, TYRE_FORCE_FIELDS, spatial_force_list_value

SMOOTHING_SPEED_MPS = 0.1  # circumferential speed below which the moment fades linearly to 0


def rolling_moment_Nm(crr: float, fz_N: float, omega_abs_radps: float, tyre) -> float:
    """Rolling-resistance moment about the axle [N m] (+ drives forward, so <= 0 when rolling
    forward) of a tyre at load ``fz_N`` spinning at ``omega_abs_radps``."""
    if fz_N <= 0.0:
        return 0.0
    radius = tyre.UNLOADED_RADIUS - fz_N / tyre.VERTICAL_STIFFNESS
    fade = float(np.clip(omega_abs_radps * radius / SMOOTHING_SPEED_MPS, -1.0, 1.0))
    return -crr * fz_N * radius * fade


class RollingResistanceMoment(LeafSystem):
    """Input ``tyre_forces`` (the tyre system's output); output ``spatial_forces``: one pure
    torque about world y per wheel on its tyre body."""

    def __init__(self, *, crr, tyre, tyre_body_indices):
        super().__init__()
        self.set_name("rolling_resistance")
        self._crr = float(crr)
        self._tyre = tyre
        self._bodies = tuple(tyre_body_indices)
        self._input = self.DeclareVectorInputPort(
            "tyre_forces", len(TYRE_FORCE_FIELDS) * len(self._bodies)
        )
        self.DeclareAbstractOutputPort("spatial_forces", spatial_force_list_value, self._calc)

    def _calc(self, context, output):
        data = self._input.Eval(context)
        fields = len(TYRE_FORCE_FIELDS)
        forces = []
        for i, body in enumerate(self._bodies):
            moment = rolling_moment_Nm(
                self._crr, data[fields * i + FZ], data[fields * i + OMEGA], self._tyre
            )
            force = ExternallyAppliedSpatialForce()
            force.body_index = body
            force.p_BoBq_B = np.zeros(3)
            force.F_Bq_W = SpatialForce(np.array([0.0, moment, 0.0]), np.zeros(3))
            forces.append(force)
        output.set_value(forces)


@register
class RollingResistance(Effect):
    name = "rolling_resistance"
    description = "tyre rolling resistance, a moment -Crr Fz r on each wheel opposing its rolling"
    parameters = (
        EffectParameter(
            "crr",
            "1",
            0.0,
            0.03,
            0.0,
            "rolling resistance coefficient Crr",
            plausible=(0.003, 0.03),
            source="pneumatic kick-scooter tyres on asphalt 0.005-0.01, small solid tyres "
            "0.02-0.03 (SAE J2452 style coast-down values)",
        ),
    )
    signals = ("speed_mps", "ax_deck_mps2", "omega_front_radps", "omega_rear_radps")

    def spatial_forces(self, build, values):
        if values["crr"] == 0.0:
            return []
        system = build.builder.AddSystem(
            RollingResistanceMoment(
                crr=values["crr"],
                tyre=build.layout.tyre,
                tyre_body_indices=build.layout.tyre_body_indices,
            )
        )
        build.builder.Connect(build.tyre_forces_output_port(), system.get_input_port())
        build.systems[self.name] = system
        return [system.get_output_port()]
