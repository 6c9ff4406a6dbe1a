"""Hub motor and brakes of the scooter: wheel-torque commands from the rider's commands.

Vella et al. (2026) Fig. 3, after the characterisation in Vella & Vigliani, SAE Int J Veh Dyn
Stab NVH 7 (2022) 35-51, doi:10.4271/10-07-01-0003:

* driving: the front hub motor gives T_f = S_a * T_max(omega_f): full torque at low speed, then
  limited by power, falling linearly to zero over the last ``fade_kmh`` before the 25 km/h cut-off
  (speed as the controller estimates it, omega_f times the speedometer radius);
* braking: the motor (E-ABS regenerative braking) and the rear disc give torques proportional to
  the brake-lever position S_b, linked by one proportional relationship (one lever).

The brake torques are friction *capacities*: the tyre system applies them as Coulomb friction that
can hold a wheel locked and never drives it backwards (``tyre.solve_wheel_spin``).

The characteristic is a closed-form expression, so the system is Drake's C++
``SymbolicVectorSystem`` built from it: no Python callback runs during a simulation.
"""

import dataclasses
import math

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, if_then_else, max, min
from pydrake.systems.primitives import SymbolicVectorSystem

# Input and output layout of the powertrain system.
POWERTRAIN_INPUTS = ("throttle", "brake", "omega_front_radps")
POWERTRAIN_OUTPUTS = (
    "front_drive_torque_Nm",
    "front_brake_capacity_Nm",
    "rear_drive_torque_Nm",
    "rear_brake_capacity_Nm",
)


@dataclasses.dataclass
class PowertrainParams:
    """Motor and brake characteristics. Units in the field names.

    Sources and assumptions (sdf/powertrain.md explains them in full): Xiaomi Pro 2, 300 W rated
    and about 600 W peak hub motor; peak wheel torque and power chosen so that 25 km/h is reached
    within the paper's 15 s acceleration phase; brake torques chosen so that, with a 76 kg rider,
    heavy braking (S_b = 1) locks the rear wheel and medium (S_b = 0.5) does not, as the paper
    observes (section 4: rear lock in heavy braking only).
    """

    motor_peak_torque_Nm: float = 18.0  # wheel torque at low speed and S_a = 1
    motor_peak_power_W: float = 500.0  # above the corner speed the torque is P / omega
    cutoff_speed_kmh: float = 25.0  # assistance limit (German eKFV, EN 17128)
    fade_kmh: float = 1.5  # linear torque fade just below the cut-off
    speedometer_radius_m: float = 0.104  # radius the controller converts wheel speed with
    front_brake_torque_Nm: float = 10.0  # motor (E-ABS) braking torque at S_b = 1
    rear_brake_torque_Nm: float = 30.0  # disc braking torque at S_b = 1

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"powertrain parameter {field.name} = {value!r}: must be >= 0")
        for name in ("speedometer_radius_m", "cutoff_speed_kmh", "motor_peak_power_W"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"powertrain parameter {name} = {getattr(self, name)}: must be > 0"
                )
        if self.fade_kmh >= self.cutoff_speed_kmh:
            raise ValueError(
                f"powertrain fade_kmh = {self.fade_kmh} must be below cutoff_speed_kmh = "
                f"{self.cutoff_speed_kmh}"
            )

    @property
    def cutoff_wheel_speed_radps(self) -> float:
        """Front wheel speed [rad/s] at which the motor stops driving."""
        return self.cutoff_speed_kmh / 3.6 / self.speedometer_radius_m

    @property
    def fade_wheel_speed_radps(self) -> float:
        """Front wheel speed [rad/s] below which the cut-off does not act (the fade's start)."""
        return self.cutoff_wheel_speed_radps * (1.0 - self.fade_kmh / self.cutoff_speed_kmh)


def motor_torque_expression(params: PowertrainParams, throttle, omega_front) -> Expression:
    """Driving torque T_f [N m] of the hub motor at throttle S_a and front wheel speed [rad/s]."""
    omega_cut = params.cutoff_wheel_speed_radps
    omega_fade = params.fade_wheel_speed_radps
    power_limited = params.motor_peak_power_W / max(omega_front, 1e-6)
    torque = min(params.motor_peak_torque_Nm, power_limited)
    if params.fade_kmh > 0.0:
        fade = min(1.0, max(0.0, (omega_cut - omega_front) / (omega_cut - omega_fade)))
    else:
        fade = 1.0  # hard cut-off
    level = min(1.0, max(0.0, throttle))
    return if_then_else(omega_front >= omega_cut, 0.0, level * torque * fade)


def brake_capacity_expressions(params: PowertrainParams, brake) -> tuple[Expression, Expression]:
    """Front (motor) and rear (disc) friction torque capacities [N m] at lever position S_b."""
    level = min(1.0, max(0.0, brake))
    return level * params.front_brake_torque_Nm, level * params.rear_brake_torque_Nm


def MakePowertrain(params: PowertrainParams) -> SymbolicVectorSystem:
    """The powertrain as a C++ system.

    Input port (size 3): [throttle, brake, omega_front_radps] (POWERTRAIN_INPUTS).
    Output port (size 4): [front_drive_torque_Nm, front_brake_capacity_Nm, rear_drive_torque_Nm,
    rear_brake_capacity_Nm] (POWERTRAIN_OUTPUTS), i.e. per wheel [drive, brake capacity] as the
    tyre system's wheel_torque_commands input expects.
    """
    u = MakeVectorVariable(len(POWERTRAIN_INPUTS), "u")
    throttle, brake, omega_front = u
    front_brake, rear_brake = brake_capacity_expressions(params, brake)
    outputs = np.array(
        [
            motor_torque_expression(params, throttle, omega_front),
            front_brake,
            Expression(0.0),
            rear_brake,
        ]
    )
    system = SymbolicVectorSystem(input=u, output=outputs)
    system.set_name("powertrain")
    return system
