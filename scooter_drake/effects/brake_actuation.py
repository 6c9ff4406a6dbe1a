"""Brake actuation dynamics: dead time and first-order lag of the brake torque after the lever.

A cable-operated disc and a motor controller's E-ABS do not follow the lever at once: cable slack
and pad clearance give a dead time (tens of ms), the caliper and the controller's torque ramp a
lag. Both act on S_b after the driver (the logged ``brake`` column stays the lever command) and
before the powertrain, so they act on both brake torques; the throttle passes unchanged.

Discrete-time, at the plant step h (``numerics.time_step_s``), all C++ systems (no Python runs
during a step): Demultiplexer -> ``DiscreteTimeDelay`` of N = floor(T_d / h) steps
(:func:`whole_step_delay`) -> one ``LinearSystem`` for the fractional step and the lag ->
Multiplexer. The plant holds each
command over a step, so the filter gives the plant the *step average* of the continuous-time
response, which keeps the delay continuous in T_d (tuning needs that) and its impulse exact:

* fractional delay f = T_d / h - N: a held signal delayed by f h averages over a step to
  v_k = (1 - f) u_k + f u_(k-1);
* lag tau: x is the continuous lag's output at the step times, x_(k+1) = a x_k + (1 - a) v_k with
  a = exp(-h / tau) (exact for the held v_k); the step average is
  y_k = v_k + (x_k - v_k) (tau / h) (1 - a).

So a lever step reaches the brakes as 1 - exp(-(t - T_d) / tau) from T_d on, and a stop that
does not lock a wheel (braking force proportional to the brake torque) is delayed by T_d + tau:
the speed after the transient is lower by a (T_d + tau), a the deceleration.
"""

import math

import numpy as np
from pydrake.systems.primitives import (
    Demultiplexer,
    DiscreteTimeDelay,
    LinearSystem,
    Multiplexer,
)

from scooter_drake.effects.base import Effect, EffectParameter, register


def delay_split(dead_time_s: float, step_s: float) -> tuple[int, float]:
    """(N whole steps, fraction f in [0, 1)) of ``dead_time_s`` at step ``step_s``."""
    steps = dead_time_s / step_s
    whole = int(math.floor(steps + 1e-9))
    fraction = steps - whole
    if fraction < 1e-9:
        fraction = 0.0
    return whole, fraction


def whole_step_delay(step_s: float, steps: int, size: int) -> DiscreteTimeDelay:
    """A delay of ``steps`` >= 1 plant steps as a discrete consumer (the plant) sees it.

    Drake's ``DiscreteTimeDelay(h, n)`` outputs, after its update at t_k, the input of t_(k-n);
    a system updating at the same t_k reads the output *before* that update, u(t_(k-n-1)). So n
    is ``steps`` - 1 (the test checks the shift on a step input).
    """
    return DiscreteTimeDelay(step_s, steps - 1, size)


def fraction_and_lag_system(fraction: float, tau_s: float, step_s: float) -> LinearSystem:
    """States [u_(k-1), x]; input u_k; output y_k (see the module docstring)."""
    a = math.exp(-step_s / tau_s) if tau_s > 0.0 else 0.0
    c = (tau_s / step_s) * (1.0 - a) if tau_s > 0.0 else 0.0
    # v = (1 - f) u + f s1
    A = np.array([[0.0, 0.0], [(1.0 - a) * fraction, a]])
    B = np.array([[1.0], [(1.0 - a) * (1.0 - fraction)]])
    C = np.array([[(1.0 - c) * fraction, c]])
    D = np.array([[(1.0 - c) * (1.0 - fraction)]])
    return LinearSystem(A, B, C, D, step_s)


@register
class BrakeActuation(Effect):
    name = "brake_actuation"
    acts_before_onset = False  # changes nothing in the settled cruise
    description = "dead time and first-order lag of the brake torque after the lever command"
    parameters = (
        EffectParameter(
            "dead_time_s",
            "s",
            0.0,
            0.15,
            0.0,
            "delay lever -> brake torque",
            plausible=(0.0, 0.1),
            source="cable or hydraulic brake: free play and pad clearance take 10-80 ms",
        ),
        EffectParameter(
            "time_constant_s",
            "s",
            0.0,
            0.3,
            0.0,
            "first-order lag time constant",
            plausible=(0.0, 0.2),
            source="brake pressure or cable-tension build-up: 20-150 ms",
        ),
    )
    signals = (
        "ax_deck_mps2",
        "speed_mps",
        "omega_front_radps",
        "omega_rear_radps",
        "gyro_trunk_y_radps",
        "gyro_thigh_z_radps",
        "gyro_shank_z_radps",
    )

    def command_filter(self, build, commands_port, values):
        dead, tau = values["dead_time_s"], values["time_constant_s"]
        if dead == 0.0 and tau == 0.0:
            return commands_port
        builder = build.builder
        step = build.config.numerics.time_step_s
        whole, fraction = delay_split(dead, step)
        split = builder.AddSystem(Demultiplexer(2))
        split.set_name("brake_actuation_split")
        builder.Connect(commands_port, split.get_input_port())
        brake = split.get_output_port(1)
        if whole > 0:
            delay = builder.AddSystem(whole_step_delay(step, whole, 1))
            delay.set_name("brake_actuation_dead_time")
            builder.Connect(brake, delay.get_input_port())
            brake = delay.get_output_port()
        if fraction > 0.0 or tau > 0.0:
            lag = builder.AddSystem(fraction_and_lag_system(fraction, tau, step))
            lag.set_name("brake_actuation_lag")
            builder.Connect(brake, lag.get_input_port())
            brake = lag.get_output_port()
        join = builder.AddSystem(Multiplexer(2))
        join.set_name("brake_actuation_join")
        builder.Connect(split.get_output_port(0), join.get_input_port(0))
        builder.Connect(brake, join.get_input_port(1))
        return join.get_output_port()
