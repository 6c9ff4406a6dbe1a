"""Shared plant look-ups of the effect modules (no effect is registered here).

The effects that act on the wheels need what the builder's tyre system knows (which body is a
tyre, where the hub sits on the deck, the wheel's spin inertia, the indices in the plant state),
and the tyre system itself. ``diagram._add_tyres`` stores the tyre system in ``systems`` only
after the ``spatial_forces`` hooks have run, so it is looked up in the builder by its name.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ExternallyAppliedSpatialForce

from scooter_drake.diagram import WHEELS
from scooter_drake.systems.tyre import DeckIndices, WheelGeometry

TYRE_SYSTEM_NAME = "tyres"


def tyre_system(builder, systems: dict):
    """The builder's tyre system (``systems['tyres']`` once it is there, else by name)."""
    if "tyres" in systems:
        return systems["tyres"]
    return builder.GetSubsystemByName(TYRE_SYSTEM_NAME)


def spin_inertia(plant, joint_name: str) -> float:
    """Effective inertia of a wheel joint, 1 / (M^-1)_jj at the default configuration [kg m^2]
    (as the builder gives the tyre system)."""
    context = plant.CreateDefaultContext()
    index = plant.GetJointByName(joint_name).velocity_start()
    return 1.0 / np.linalg.inv(plant.CalcMassMatrix(context))[index, index]


def wheel_geometries(plant) -> tuple[WheelGeometry, ...]:
    """The wheels in the builder's order (``diagram.WHEELS``), as the tyre system sees them."""
    wheels = []
    for wheel in WHEELS:
        joint = plant.GetJointByName(f"{wheel}_wheel_spin")
        p_DH = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()
        wheels.append(
            WheelGeometry(
                name=wheel,
                hub_in_deck_x_m=float(p_DH[0]),
                hub_in_deck_z_m=float(p_DH[2]),
                spin_inertia_kgm2=spin_inertia(plant, joint.name()),
                tyre_body_index=plant.GetBodyByName(f"{wheel}_tyre").index(),
                index_spin=joint.position_start(),
            )
        )
    return tuple(wheels)


def deck_indices(plant) -> DeckIndices:
    def position(joint_name: str) -> int:
        return plant.GetJointByName(joint_name).position_start()

    return DeckIndices(
        x=position("deck_x"),
        z=position("deck_z"),
        pitch=position("deck_pitch"),
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
    )


def rolling_mass_kg(plant, context, radius_m: float) -> float:
    """Mass the forward motion carries with both wheels rolling at radius ``radius_m`` [kg]:
    u^T M u with u = (deck x velocity 1, wheel spins 1/r), the kinetic energy per v^2 / 2. The
    deceleration of a rolling scooter under a forward force F is F / this (hand calculations)."""
    u = np.zeros(plant.num_velocities())
    u[plant.GetJointByName("deck_x").velocity_start()] = 1.0
    for wheel in WHEELS:
        u[plant.GetJointByName(f"{wheel}_wheel_spin").velocity_start()] = 1.0 / radius_m
    return float(u @ plant.CalcMassMatrix(context) @ u)


def spatial_force_list_value(forces=()):
    """An abstract value holding a list of ExternallyAppliedSpatialForce."""
    return Value[list[ExternallyAppliedSpatialForce]](list(forces))
