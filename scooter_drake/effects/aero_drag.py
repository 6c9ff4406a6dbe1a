"""Aerodynamic drag of scooter and standing rider: F = -1/2 rho CdA v |v| at the rider's CoM.

A standing rider presents about 0.5-0.7 m^2 of CdA (upright cyclists: 0.5-0.6 m^2, Wilson,
Bicycling Science, 3rd ed., 2004, Table 5.1); the model without it coasts at constant speed.
At 25 km/h and CdA = 0.6 m^2 the drag is 17.5 N, a deceleration of 0.19 m/s^2: small against
braking, but it shapes the cruise (the motor must supply it) and the final part of a light stop.
The force acts at the height of the rider's CoM, so it also pitches the deck.
"""

import math

from pydrake.systems.framework import LeafSystem

from scooter_drake.effects._forces import force_list_model, horizontal_force
from scooter_drake.effects.base import Effect, EffectParameter, register

AIR_DENSITY_KGPM3 = 1.2  # at 20 degC, sea level


class AeroDragForce(LeafSystem):
    """Drag on the deck body at a point ``height_m`` above the deck frame origin.

    Input ``plant_state`` (plant [q; v]); output ``spatial_forces`` (one force on the deck,
    expressed in world). The deck's forward velocity is read from the state.
    """

    def __init__(self, *, cda_m2, height_m, deck_body_index, state_size, vx_index):
        super().__init__()
        self.set_name("aero_drag")
        self._k = 0.5 * AIR_DENSITY_KGPM3 * cda_m2
        self._height = height_m
        self._body = deck_body_index
        self._vx = vx_index
        self._state = self.DeclareVectorInputPort("plant_state", state_size)
        self.DeclareAbstractOutputPort("spatial_forces", force_list_model, self._calc)

    def _calc(self, context, output):
        v = float(self._state.Eval(context)[self._vx])
        output.set_value([horizontal_force(self._body, self._height, -self._k * v * abs(v))])


@register
class AeroDrag(Effect):
    name = "aero_drag"
    force_law_terms = ("v^2",)  # -rho C_d A v^2 / 2
    description = "aerodynamic drag of scooter and rider, -1/2 rho CdA v|v| at the rider's CoM"
    parameters = (
        EffectParameter(
            "cda_m2",
            "m^2",
            0.0,
            1.5,
            0.0,
            "drag area Cd * A",
            plausible=(0.3, 1.0),
            source="standing rider on an e-scooter: C_d A about 0.5-0.7 m^2 (upright cyclists "
            "0.5-0.7 m^2, Wilson, Bicycling Science, 2004, ch. 5); 0.3-1.0 allows for clothing, "
            "posture and the scooter",
        ),
    )
    signals = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps")

    @classmethod
    def force_law_coefficients(cls, values: dict) -> dict[str, float]:
        return {"v^2": -0.5 * AIR_DENSITY_KGPM3 * float(values["cda_m2"])}

    def spatial_forces(self, build, values):
        if values["cda_m2"] == 0.0:
            return []
        # Rider CoM above the deck frame.
        com_height = build.config.model.lumped_rider_com_in_deck_m[2]
        deck = build.layout.deck
        system = build.builder.AddSystem(
            AeroDragForce(
                cda_m2=values["cda_m2"],
                height_m=com_height,
                deck_body_index=build.layout.deck_body_index,
                state_size=build.layout.state_size,
                vx_index=deck.num_positions + deck.x,
            )
        )
        build.builder.Connect(build.plant.get_state_output_port(), system.get_input_port())
        return [system.get_output_port()]


def drag_force_N(cda_m2: float, speed_mps: float) -> float:
    """Drag force [N] (negative: rearward) at forward speed ``speed_mps``."""
    return (
        -0.5 * AIR_DENSITY_KGPM3 * cda_m2 * speed_mps * abs(speed_mps)
        if math.isfinite(speed_mps)
        else math.nan
    )
