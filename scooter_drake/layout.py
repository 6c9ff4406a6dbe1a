"""One description of the finalized plant, for the tyre system and every effect.

The builder (:mod:`scooter_drake.diagram`) creates one :class:`PlantLayout` right after the
plant is finalized and hands it to the tyre system and to every effect hook (through
:class:`scooter_drake.effects.base.BuildContext`): which bodies are the tyres and the deck, where
the hubs sit on the deck, the wheels' spin inertias, the deck coordinates' indices in the plant
state, the tyre's Magic Formula parameters (read once from the config's ``.tir`` file) and the
low-speed regularisation speed of the slip. Nothing else re-derives these.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from scooter_drake.config import SimulationConfig, resolve_model_path
from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal, implicit_low_speed
from scooter_drake.systems.tyre import DeckIndices, WheelGeometry

WHEELS = ("front", "rear")  # the tyre system's wheel order, and the scooter's actuator order


@dataclasses.dataclass(frozen=True)
class PlantLayout:
    """Where the scooter's parts sit in a finalized plant, and the tyre that meets the road."""

    wheels: tuple[WheelGeometry, ...]  # in WHEELS order
    deck: DeckIndices
    deck_body_index: object  # pydrake BodyIndex of the deck
    tyre: MagicFormulaLongitudinal
    low_speed_mps: float  # slip regularisation speed of the tyre system [m/s]
    forward_mass_kg: float  # 1 / (M^-1) of the deck's x coordinate at the default pose [kg]

    @property
    def state_size(self) -> int:
        """Size of the plant state [q; v]."""
        return self.deck.num_positions + self.deck.num_velocities

    @property
    def tyre_body_indices(self) -> tuple:
        return tuple(wheel.tyre_body_index for wheel in self.wheels)

    @classmethod
    def from_plant(cls, plant: MultibodyPlant, config: SimulationConfig) -> PlantLayout:
        """The layout of ``plant`` (finalized) built from ``config``'s model files."""
        context = plant.CreateDefaultContext()
        inverse_mass = np.linalg.inv(plant.CalcMassMatrix(context))
        wheels = tuple(_wheel(plant, name, inverse_mass) for name in WHEELS)
        tyre = MagicFormulaLongitudinal.from_tir(resolve_model_path(config.model.tyre_file))
        x_velocity = plant.GetJointByName("deck_x").velocity_start()
        forward_mass = 1.0 / inverse_mass[x_velocity, x_velocity]
        # Low-speed regularisation made implicit for the mass that moves with the deck (see
        # tyre.implicit_low_speed), with the slip stiffness at the static load of each wheel.
        weight = plant.CalcTotalMass(context) * config.gravity_mps2
        stiffness_sum = len(wheels) * tyre.slip_stiffness(weight / len(wheels))
        low_speed = implicit_low_speed(
            tyre.VXLOW, stiffness_sum, forward_mass, config.numerics.time_step_s
        )
        return cls(
            wheels=wheels,
            deck=_deck_indices(plant),
            deck_body_index=plant.GetBodyByName("deck").index(),
            tyre=tyre,
            low_speed_mps=low_speed,
            forward_mass_kg=forward_mass,
        )


def _wheel(plant: MultibodyPlant, name: str, inverse_mass: np.ndarray) -> WheelGeometry:
    joint = plant.GetJointByName(f"{name}_wheel_spin")
    if joint.parent_body().index() != plant.GetBodyByName("deck").index():
        raise RuntimeError(f"{joint.name()} must connect the deck to the {name} wheel")
    p_DH = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()
    velocity = joint.velocity_start()
    return WheelGeometry(
        name=name,
        hub_in_deck_x_m=float(p_DH[0]),
        hub_in_deck_z_m=float(p_DH[2]),
        # Effective inertia of the wheel joint, 1 / (M^-1)_jj at the default configuration.
        spin_inertia_kgm2=float(1.0 / inverse_mass[velocity, velocity]),
        tyre_body_index=plant.GetBodyByName(f"{name}_tyre").index(),
        index_spin=joint.position_start(),
    )


def _deck_indices(plant: MultibodyPlant) -> DeckIndices:
    def position(joint_name: str) -> int:
        return plant.GetJointByName(joint_name).position_start()

    return DeckIndices(
        x=position("deck_x"),
        z=position("deck_z"),
        pitch=position("deck_pitch"),
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
    )


def rolling_mass_kg(plant: MultibodyPlant, context, radius_m: float) -> float:
    """Mass the forward motion carries with both wheels rolling at radius ``radius_m`` [kg]:
    u^T M u with u = (deck x velocity 1, wheel spins 1/r), the kinetic energy per v^2 / 2. The
    deceleration of a rolling scooter under a forward force F is F / this (hand calculations)."""
    u = np.zeros(plant.num_velocities())
    u[plant.GetJointByName("deck_x").velocity_start()] = 1.0
    for wheel in WHEELS:
        u[plant.GetJointByName(f"{wheel}_wheel_spin").velocity_start()] = 1.0 / radius_m
    return float(u @ plant.CalcMassMatrix(context) @ u)
