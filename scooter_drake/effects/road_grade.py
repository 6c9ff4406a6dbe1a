"""Road grade: the scooter rides up (grade > 0) or down a constant slope.

The model's road stays the plane z = 0 and the world frame is the road frame (x along the road in
the direction of travel, z normal to it); on a slope of angle gamma gravity in that frame is
g_road = g (-sin gamma, 0, -cos gamma), the plant's is g_plant = (0, 0, -g). The effect adds the
difference as forces: m_i (g_road - g_plant) = m_i g (-sin gamma, 0, 1 - cos gamma) at the centre
of mass of every body i with mass (one constant list of ExternallyAppliedSpatialForce from a C++
``ConstantValueSource``: nothing runs during a step). The dynamics are those of the tilted
gravity exactly. The config is not changed, so building twice from a config never applies the
grade twice; what still uses the level-road weight g (not g cos gamma, 0.5 % more at
gamma = 0.1 rad) is numerical or transient only: the initial tyre deflection (it settles at once),
the tyre's low-speed regularisation speed, and the anatomical rider's contact sink and static
torque S (the PD term holds the 0.5 % and the along-road part, as a rider on a slope leans).

A coasting scooter going uphill therefore decelerates by g sin gamma m / m_roll (m_roll: mass
plus wheel inertias / r^2, 2 % more here): 0.48 m/s^2 at gamma = 0.05 rad (5 %).

The deck accelerometer (Drake ``Accelerometer``) is built with the plant's gravity, so it does not
see the added part; :meth:`RoadGrade.measure` adds it as a real AHRS sees it. Specific force is
f = a - g_vec, so f gains -(g_road - g_plant) = g (sin gamma, 0, cos gamma - 1) in the road frame;
on the deck axes (x_deck = (cos p, 0, -sin p), z_deck = (sin p, 0, cos p), pitch p nose-down
positive): ax += g sin gamma cos p + g (1 - cos gamma) sin p, az += g sin gamma sin p +
g (cos gamma - 1) cos p (column ``az_deck_mps2`` when the frame has one). Checks: a scooter held
by its brakes on an uphill road reads + g sin gamma (the brakes push it uphill, forward), what a
deck pitched nose-up by gamma on a level road reads (-g sin(-gamma)); a scooter coasting without
resistance reads about 0 (free fall along the slope, up to the wheels' inertia share).
Config ``effects`` order: put this before the sensor effects (imu_misalignment), whose
``measure`` should see the corrected specific force.
"""

import math

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.primitives import ConstantValueSource

from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.systems.tyre import spatial_force_list_value


def slope_gravity_forces(plant, grade_rad: float, g_mps2: float) -> list:
    """m g (-sin grade, 0, 1 - cos grade) in world at the CoM of every body with mass."""
    per_kg = g_mps2 * np.array([-math.sin(grade_rad), 0.0, 1.0 - math.cos(grade_rad)])
    forces = []
    for i in range(1, plant.num_bodies()):  # 0 is the world
        body = plant.get_body(BodyIndex(i))
        mass = body.default_mass()
        if not (math.isfinite(mass) and mass > 0.0):
            continue
        force = ExternallyAppliedSpatialForce()
        force.body_index = body.index()
        force.p_BoBq_B = np.asarray(body.default_com(), dtype=float)
        force.F_Bq_W = SpatialForce(np.zeros(3), mass * per_kg)
        forces.append(force)
    return forces


def specific_force_correction(grade_rad: float, g_mps2: float, pitch_rad):
    """(d ax, d az) [m/s^2] a real AHRS on the deck reads beyond the plant's accelerometer."""
    s, c = math.sin(grade_rad), math.cos(grade_rad)
    sp, cp = np.sin(pitch_rad), np.cos(pitch_rad)
    return g_mps2 * (s * cp + (1.0 - c) * sp), g_mps2 * (s * sp + (c - 1.0) * cp)


@register
class RoadGrade(Effect):
    name = "road_grade"
    description = "constant road slope: gravity tilted in the x-z plane, uphill positive"
    parameters = (
        EffectParameter(
            "grade_rad",
            "rad",
            -0.1,
            0.1,
            0.0,
            "slope angle, + = road rises ahead (uphill)",
            plausible=(-0.08, 0.08),
            source="streets and cycle paths: grades up to about 8 % (design guides cap cycle "
            "paths at 5-6 %); a test track is level within 1-2 %",
        ),
    )
    signals = ("speed_mps", "ax_deck_mps2", "omega_front_radps", "omega_rear_radps")

    def spatial_forces(self, build, values):
        grade = values["grade_rad"]
        if grade == 0.0:
            return []
        forces = slope_gravity_forces(build.plant, grade, build.config.gravity_mps2)
        source = build.builder.AddSystem(ConstantValueSource(spatial_force_list_value(forces)))
        source.set_name("road_grade")
        build.systems[self.name] = source
        return [source.get_output_port()]

    def measure(self, frame, values, config):
        grade = values["grade_rad"]
        if grade == 0.0:
            return frame
        out = frame.copy()
        dax, daz = specific_force_correction(
            grade, config.gravity_mps2, out["pitch_deck_rad"].to_numpy()
        )
        out["ax_deck_mps2"] = out["ax_deck_mps2"] + dax
        if "az_deck_mps2" in out:
            out["az_deck_mps2"] = out["az_deck_mps2"] + daz
        return out
