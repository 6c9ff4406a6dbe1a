"""A generic longitudinal force turned from a residual law: F = sum_k c_k term_k on the deck.

The diagnosis' law search (:mod:`scooter_drake.diagnosis.laws`) describes a residual force the
effect library does not name as a sparse sum of terms of the deck's forward speed v [m/s] and
the driver's brake lever command S_b [-]. This effect puts such a law into the model, so that
it can be fitted in the closed-loop simulator and judged like any library effect
(:mod:`scooter_drake.diagnosis.law_loop`):

    F = c_1 + c_v v + c_v2 v^2 + c_brake S_b + c_brake_v S_b v + c_brake_v2 S_b v^2   [N]

along the world x axis (the direction of travel), on the deck body at the height of the rider's
centre of mass above the deck frame origin (as :mod:`~scooter_drake.effects.aero_drag`: where a
force on scooter and rider acts when nothing says where it acts; it also pitches the deck), or
at ``com_height_fraction`` times that height (0: at the deck frame origin, the deck's pitch
axis). The height matters where a wheel slides: the force's pitching moment shifts the wheel
loads, and a sliding tyre's friction follows its load. It is a fixed choice, not a
coefficient: neutral 1 (the rider's CoM), bounds 0-1.5.
``v`` is the deck's forward velocity in the plant state; ``S_b`` the lever as the driver pulls
it (the ``driver`` system's output, index 1), before any brake-actuation filter: a law of the
lever acts while the lever is pulled whatever the brake does. The terms are those of the law
library's force terms of the same names (:data:`TERM_PARAMETERS`).

A law may act in any phase (``acts_before_onset``); it is a description, not a physical effect,
so it is offered only when named (``offered_by_default = False``). Bounds (a symmetric search
range each, larger than any force a scooter's brakes make at the 7 m/s of a cruise, about
450 N): 500 N for ``1`` and ``brake``; 100 N s/m for ``v`` and ``brake*v`` (700 N at 7 m/s);
10 N s^2/m^2 for ``v^2`` and ``brake*v^2`` (490 N at 7 m/s). A generic law has no physical
range: the plausible ranges are the bounds. At zero coefficients no system is added (whatever
the height).
"""

from pydrake.systems.framework import LeafSystem

from scooter_drake.effects._forces import force_list_model, horizontal_force
from scooter_drake.effects.base import Effect, EffectParameter, register

#: Law term -> (parameter name, unit of the coefficient, bound of |coefficient|).
TERM_PARAMETERS: dict[str, tuple[str, str, float]] = {
    "1": ("c_1_N", "N", 500.0),
    "v": ("c_v_Nspm", "N s/m", 100.0),
    "v^2": ("c_v2_Ns2pm2", "N s^2/m^2", 10.0),
    "brake": ("c_brake_N", "N", 500.0),
    "brake*v": ("c_brake_v_Nspm", "N s/m", 100.0),
    "brake*v^2": ("c_brake_v2_Ns2pm2", "N s^2/m^2", 10.0),
}
_NO_RANGE = "a generic law: no physical range"
#: The height parameter (fraction of the rider's CoM height above the deck frame origin).
HEIGHT_PARAMETER = "com_height_fraction"


def term_values(speed_mps: float, brake: float) -> dict[str, float]:
    """The value of every term at forward speed ``speed_mps`` [m/s] and lever ``brake`` [-]."""
    v, b = float(speed_mps), float(brake)
    return {"1": 1.0, "v": v, "v^2": v * v, "brake": b, "brake*v": b * v, "brake*v^2": b * v * v}


def residual_force_N(values: dict, speed_mps: float, brake: float) -> float:
    """F = sum_k c_k term_k [N] (+ forward) for the effect's parameter ``values``."""
    terms = term_values(speed_mps, brake)
    return float(sum(values.get(p, 0.0) * terms[t] for t, (p, _, _) in TERM_PARAMETERS.items()))


class ResidualForceSystem(LeafSystem):
    """The law's force on the deck body at a point ``height_m`` above the deck frame origin.

    Inputs ``plant_state`` (plant [q; v]) and ``commands`` ([S_a, S_b] of the driver); output
    ``spatial_forces`` (one force on the deck, along world x).
    """

    def __init__(self, *, values, height_m, deck_body_index, state_size, vx_index):
        super().__init__()
        self.set_name("residual_force")
        # The coefficients once, in the order 1, v, v^2 and their lever-gated products: the
        # force of a step is then two quadratics in v (the callback runs every plant step).
        c = [float(values.get(TERM_PARAMETERS[t][0], 0.0)) for t in TERM_PARAMETERS]
        self._always, self._braking = tuple(c[:3]), tuple(c[3:])
        self._height = height_m
        self._body = deck_body_index
        self._vx = vx_index
        self._state = self.DeclareVectorInputPort("plant_state", state_size)
        self._commands = self.DeclareVectorInputPort("commands", 2)
        self.DeclareAbstractOutputPort("spatial_forces", force_list_model, self._calc)

    def _calc(self, context, output):
        v = float(self._state.Eval(context)[self._vx])
        brake = float(self._commands.Eval(context)[1])
        (a0, a1, a2), (b0, b1, b2) = self._always, self._braking
        fx = a0 + v * (a1 + a2 * v) + brake * (b0 + v * (b1 + b2 * v))
        output.set_value([horizontal_force(self._body, self._height, fx)])


def _parameter(term: str) -> EffectParameter:
    name, unit, bound = TERM_PARAMETERS[term]
    what = "constant" if term == "1" else term
    return EffectParameter(
        name,
        unit,
        -bound,
        bound,
        0.0,
        f"coefficient of the {what} term of the longitudinal force [{unit}], + forward",
        plausible=(-bound, bound),
        source=_NO_RANGE,
    )


@register
class ResidualForce(Effect):
    name = "residual_force"
    description = (
        "a residual law as a longitudinal force on the deck: sum of c_k term_k over 1, v, v^2, "
        "S_b, S_b v, S_b v^2"
    )
    parameters = (
        *(_parameter(term) for term in TERM_PARAMETERS),
        EffectParameter(
            HEIGHT_PARAMETER,
            "1",
            0.0,
            1.5,
            1.0,
            "height of the point of application over the rider's CoM height above the deck "
            "frame origin (0: at the deck, 1: at the rider's CoM)",
            plausible=(0.0, 1.5),
            source="where a force on scooter and rider acts: from the deck to above the CoM",
        ),
    )
    signals = ("ax_deck_mps2", "omega_front_radps", "omega_rear_radps")
    acts_before_onset = True  # a law may act in any phase
    offered_by_default = False  # a description, offered only when named

    def spatial_forces(self, build, values):
        active = {p: float(values[p]) for p, _, _ in TERM_PARAMETERS.values() if values[p] != 0.0}
        if not active:
            return []
        deck = build.layout.deck
        com_height_m = build.config.model.lumped_rider_com_in_deck_m[2]  # above the deck frame
        system = build.builder.AddSystem(
            ResidualForceSystem(
                values=active,
                height_m=float(values[HEIGHT_PARAMETER]) * com_height_m,
                deck_body_index=build.layout.deck_body_index,
                state_size=build.layout.state_size,
                vx_index=deck.num_positions + deck.x,
            )
        )
        build.builder.Connect(build.plant.get_state_output_port(), system.get_input_port(0))
        build.builder.Connect(build.systems["driver"].get_output_port(), system.get_input_port(1))
        build.systems[self.name] = system
        return [system.get_output_port()]
