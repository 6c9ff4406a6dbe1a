"""Shared test support: the short maneuver, the controlled rig, and truth-only effects.

Truth-only effects are written here, in the tests, never in the library: longitudinal forces on
the deck's x coordinate (at the deck's pitch axis) given by a law of the forward speed v and the
lever command S_b. Each hook is module level, so a rig may pickle it.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem

from scooter_drake.config import SimulationConfig
from scooter_drake.runs.rig import RigConfig, run_rig
from scooter_drake.runs.sensors import (
    RunVariation,
    SensorConfig,
    ahrs_accelerometer,
    opal_gyroscope,
)


def short():
    """2 s standstill, 2 s throttle ramp, 10 s acceleration, 3 s braking (lumped rider)."""
    config = SimulationConfig()
    config.maneuver.standstill_s = 2.0
    config.maneuver.throttle_ramp_s = 2.0
    config.maneuver.acceleration_s = 10.0
    config.maneuver.braking_s = 3.0
    return config


def controlled_rig(truth, folder, extra_systems=()):
    """One run per level; sensor noise on, sensor biases and run-to-run variation off."""
    sensors = SensorConfig(
        accelerometer=dataclasses.replace(ahrs_accelerometer(), bias=0.0, bias_sd=0.0),
        gyroscope=dataclasses.replace(opal_gyroscope(), bias=0.0, bias_sd=0.0),
    )
    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    rig = RigConfig(truth=truth, repetitions=1, seed=11, sensors=sensors, variation=variation)
    run_rig(rig, folder, progress=False, extra_systems=extra_systems)
    return folder


class TruthForce(LeafSystem):
    """A force ``law(v, brake)`` [N] on the deck's x coordinate (v [m/s], brake = S_b [-])."""

    def __init__(self, plant, law):
        super().__init__()
        self._law = law
        self._iv = plant.GetJointByName("deck_x").velocity_start()
        self._vx = plant.num_positions() + self._iv
        self._nv = plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._commands = self.DeclareVectorInputPort("commands", 2)
        self.DeclareVectorOutputPort("generalized_force", self._nv, self._calc)

    def _calc(self, context, output):
        tau = np.zeros(self._nv)
        brake = self._commands.Eval(context)[1]
        tau[self._iv] = self._law(self._state.Eval(context)[self._vx], brake)
        output.SetFromVector(tau)


def add_truth_force(builder, plant, systems, law):
    force = builder.AddSystem(TruthForce(plant, law))
    builder.Connect(plant.get_state_output_port(), force.get_input_port(0))
    builder.Connect(systems["driver"].get_output_port(), force.get_input_port(1))
    if "generalized_forces" in systems:  # the builder sums them (the symbolic tyres add one)
        systems["generalized_forces"].append(force.get_output_port())
    else:
        builder.Connect(force.get_output_port(), plant.get_applied_generalized_force_input_port())


def lever_drag_law(v, brake):
    """-5 N s/m x S_b x v while the lever is pulled (a foot dragged on the rear fender): 35 N
    at 7 m/s, the size of the library's drag at 0.6 m^2 (18 N) or a 2 % grade (17 N)."""
    return -5.0 * brake * v


def viscous_law(v, brake):
    """-3 N s/m x v in every moving phase (a dragging bearing or a towed load): 21 N at 7 m/s."""
    return -3.0 * v


def braking_drag_law(v, brake):
    """-0.5 N s^2/m^2 x S_b x v^2: the rider stands up into the wind while braking (24 N at
    7 m/s), drag-like in form but only while the lever is pulled."""
    return -0.5 * brake * v * v


def lever_drag(builder, plant, systems):
    add_truth_force(builder, plant, systems, lever_drag_law)


def viscous(builder, plant, systems):
    add_truth_force(builder, plant, systems, viscous_law)


def braking_drag(builder, plant, systems):
    add_truth_force(builder, plant, systems, braking_drag_law)


def proof_line(case: str, diagnosis) -> str:
    """One line of the proofs table (printed; ``pytest -s`` shows it): verdict, what was
    chosen with its fitted values, the residual over its floor before and after, the
    rejected candidates, and the law closed in the loop."""
    chosen = ", ".join(
        f"{name} " + " ".join(f"{v:.4g}" for v in diagnosis.augmented.effects[name].values())
        for name in diagnosis.chosen
    )
    rejected = ", ".join(f"{r['effect']} {r['reason']}" for r in diagnosis.rejected)
    loop = diagnosis.law_loop
    law = (
        " ".join(f"{t}={c:.3g}" for t, c in loop.coefficients.items())
        + f" fit -{loop.fit_drop_percent:.0f}% held -{loop.held_drop_percent:.0f}%"
        if loop is not None
        else ""
    )
    line = (
        f"[proof] {case} | {diagnosis.verdict} | {chosen or 'none'} | "
        f"{diagnosis.before_over_floor:.3g} -> {diagnosis.remaining_over_floor:.3g} "
        f"({' '.join(diagnosis.worst)}) | {rejected or '-'} | {law or '-'}"
    )
    print("\n" + line)
    return line
