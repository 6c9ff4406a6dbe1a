"""Finite brake-lever rate: the rider squeezes the lever at one rate at every braking level.

The paper's driver steps S_b from 0 to its level at t_b. A rider's hand takes a finite time to
pull the lever, and pulls at about the same rate whatever the level (a light brake is a short
pull, not a slow one), so the lever command after the onset is

    S_b(t) = min(S_b, (t - t_b) / T_full),

T_full the time a full pull (S_b 0 -> 1) takes. The command replaces the driver's: one C++
``TrajectorySource`` with the same throttle and the ramped brake (first-order hold), so no
Python runs during a step. Before t_b nothing changes. Found by ``experiments/paper_peaks.py``
on the paper's measured peaks (full pull 0.19 s).
"""

import numpy as np
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.systems.driver import command_trajectory


@register
class LeverRate(Effect):
    """Brake lever pulled at a finite rate: S_b(t) = min(S_b, (t - t_b) / full_lever_time_s)."""

    name = "lever_rate"
    acts_before_onset = False  # changes nothing in the settled cruise
    description = "rider pulls the brake lever at one finite rate at every braking level"
    parameters = (
        EffectParameter(
            "full_lever_time_s",
            "s",
            0.0,
            0.6,
            0.0,
            "time a full pull (S_b 0 -> 1) takes",
            plausible=(0.0, 0.4),
            source="a hand squeezes a brake lever fully in 0.1-0.3 s in an emergency stop",
        ),
    )
    signals = ("ax_deck_mps2", "gyro_thigh_z_radps", "gyro_shank_z_radps")

    def command_filter(self, build, commands_port, values):
        full = float(values["full_lever_time_s"])
        if full <= 0.0:
            return commands_port
        maneuver = build.config.maneuver
        t_b, level = maneuver.t_brake_s, maneuver.braking_level
        base = command_trajectory(maneuver)  # [S_a, S_b]; only S_b after t_b changes
        # every break before t_b, the end of the throttle's step at t_b - STEP_WIDTH_S too:
        # without it the throttle faded linearly from the ramp's end to 0 at t_b (session 9)
        times = [t for t in base.get_segment_times() if t < t_b - 1e-9]
        samples = [base.value(t).ravel() for t in times]
        for t in (t_b, min(t_b + level * full, maneuver.duration_s), maneuver.duration_s):
            if t > times[-1] + 1e-9:
                times.append(t)
                samples.append(np.array([0.0, min(level, (t - t_b) / full)]))
        source = build.builder.AddSystem(
            TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, np.array(samples).T))
        )
        source.set_name("driver_lever_rate")
        return source.get_output_port()  # replaces the driver's (time-only) commands
