"""Neuromuscular delay of the rider's reflex control: the Table 6 PD acts on a delayed state.

The paper's PD term (Eq. 2, Table 6 gains) stands for the rider's active, reflex muscle control,
which acts with a latency: 30-50 ms for the short-latency stretch reflex, 50-100 ms for the
long-latency and 100-150 ms for voluntary corrections (e.g. Kearney & Hunter, Crit Rev Biomed
Eng 18 (1990) 55-87). The extra posture stiffness this model adds (``model.rider_extra_*``:
intrinsic muscle stiffness) and the static term S stay instantaneous.

SAP applies the whole PD implicitly at the current state, so this effect adds the difference
between the delayed and the current reflex PD through the ``rider_torques`` hook:

    tau_extra = K_r (q(t) - q(t - T)) + D_r (v(t) - v(t - T))

on every actuated rider DoF with a Table 6 gain (``config.TUNED_RIDER_DOFS``, both sides;
K_r, D_r those gains from ``config.model.rider_gains``; other DoFs, the lumbar joint of the
lumbar variant included, get 0), so that the total reflex torque is
-K_r (q(t - T) - q0) - D_r v(t - T). Delay line (all C++): AffineSystem selecting
[q_a - q0; v_a] from the plant state (the deviation from the initial posture, so the line's
zero initial buffer is the rider's initial state), ``DiscreteTimeDelay`` of N whole plant
steps, one more step for the fractional part f (linear interpolation
(1 - f) x_(t-Nh) + f x_(t-(N+1)h), continuous in T), and a MatrixGain
[G, -(1 - f) G, -f G], G = [diag K_r, diag D_r]. The current part is explicit (start-of-step
state) while SAP's PD is implicit, so the cancellation leaves K_r (q_(k+1) - q_k) ~ K_r v h:
about 0.04 N m at the knee (K_r 19 N m/rad) at 1 rad/s, negligible. Only meaningful with the
anatomical rider (the hook is called only then).
"""

import numpy as np
from pydrake.systems.primitives import AffineSystem, DiscreteTimeDelay, MatrixGain, Multiplexer

from scooter_drake.config import TUNED_RIDER_DOFS
from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.effects.brake_actuation import delay_split


def reflex_gains(plant, rider_instance, config) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(joint names, K_r, D_r) in the rider's actuator order: the Table 6 gains, 0 elsewhere.

    The lumbar joint's gain (effect lumbar_compliance) is not a reflex gain but the lumped
    compliance of the lumbar spine, and stays instantaneous like the extra posture stiffness."""
    names, kp, kd = [], [], []
    for index in plant.GetJointActuatorIndices(rider_instance):
        name = plant.get_joint_actuator(index).joint().name()
        dof = name.removeprefix("right_").removeprefix("left_")
        gains = (0.0, 0.0)
        if dof in TUNED_RIDER_DOFS:
            gains = config.model.rider_gains.get(dof, gains)
        names.append(name)
        kp.append(float(gains[0]))
        kd.append(float(gains[1]))
    return names, np.array(kp), np.array(kd)


def add_delayed_reflex(builder, plant, rider_info, config, delay_s: float):
    """Add the delay line and gains; returns the output port (rider actuation order).

    The line carries the deviation [q_a - q0; v_a] from the Table 5 posture at rest, the
    rider's initial state, so that its initial (zero) buffer is the initial state: a fresh
    simulation starts without a kick (restarts carry the buffer in their saved state).
    """
    rider_instance = rider_info.instance
    names, kp, kd = reflex_gains(plant, rider_instance, config)
    n = len(names)
    nq = plant.num_positions()
    select = np.zeros((2 * n, plant.num_multibody_states()))
    for row, index in enumerate(plant.GetJointActuatorIndices(rider_instance)):
        joint = plant.get_joint_actuator(index).joint()
        select[row, joint.position_start()] = 1.0
        select[n + row, nq + joint.velocity_start()] = 1.0
    step = config.numerics.time_step_s
    whole, fraction = delay_split(delay_s, step)
    reference = np.concatenate([[rider_info.q0[name] for name in names], np.zeros(n)])
    selection = builder.AddSystem(
        AffineSystem(
            np.zeros((0, 0)),
            np.zeros((0, select.shape[1])),
            np.zeros(0),
            np.zeros((2 * n, 0)),
            select,
            -reference,
        )
    )
    selection.set_name("reflex_state")
    builder.Connect(plant.get_state_output_port(), selection.get_input_port())
    current = selection.get_output_port()
    # Drake (1.51) updates the plant first: at its update at t_k the line samples x_(k+1), so
    # DiscreteTimeDelay(h, N) on the plant state gives the plant x_(k-N) at t_k (N = 0: x_k),
    # while a delay reading another delay's output adds n + 1 steps (the unit test checks both).
    line = builder.AddSystem(DiscreteTimeDelay(step, whole, 2 * n))
    line.set_name("reflex_delay")
    builder.Connect(current, line.get_input_port())
    delayed = line.get_output_port()
    one_more = builder.AddSystem(DiscreteTimeDelay(step, 0, 2 * n))
    one_more.set_name("reflex_delay_fraction")
    builder.Connect(delayed, one_more.get_input_port())
    gain = np.hstack([np.diag(kp), np.diag(kd)])
    mux = builder.AddSystem(Multiplexer([2 * n, 2 * n, 2 * n]))
    mux.set_name("reflex_states")
    builder.Connect(current, mux.get_input_port(0))
    builder.Connect(delayed, mux.get_input_port(1))
    builder.Connect(one_more.get_output_port(), mux.get_input_port(2))
    combined = np.hstack([gain, -(1.0 - fraction) * gain, -fraction * gain])
    torque = builder.AddSystem(MatrixGain(combined))
    torque.set_name("reflex_delay_torque")
    builder.Connect(mux.get_output_port(), torque.get_input_port())
    return torque.get_output_port()


@register
class NeuromuscularDelay(Effect):
    name = "neuromuscular_delay"
    acts_before_onset = False  # changes nothing in the settled cruise
    reads_rider_gains = True  # K_r, D_r are in its MatrixGain
    description = "reflex latency: the rider's Table 6 PD acts on the state of delay_s ago"
    parameters = (
        EffectParameter(
            "delay_s",
            "s",
            0.0,
            0.15,
            0.0,
            "delay of the reflex (Table 6) PD",
            plausible=(0.02, 0.12),
            source="short- and long-latency stretch reflexes of the leg and trunk: 30-100 ms",
        ),
    )
    signals = ("gyro_trunk_y_radps", "gyro_thigh_z_radps", "gyro_shank_z_radps")

    def rider_torques(self, build, values):
        if values["delay_s"] == 0.0:
            return []
        port = add_delayed_reflex(
            build.builder, build.plant, build.systems["rider"], build.config, values["delay_s"]
        )
        return [port]
