# Powertrain and brake parameters of the Xiaomi Mi Electric Scooter Pro 2 model
# (Vella et al. 2026, Fig. 3; characterisation in Vella & Vigliani, SAE Int J Veh Dyn Stab NVH 7
# (2022) 35-51, doi:10.4271/10-07-01-0003). Loaded by scooter_drake.config.default_powertrain().
# The paper shows the characteristics as curves without numbers; the values below are chosen so
# that the documented behaviour holds, and each choice is stated.

# Hub motor, driving (Fig. 3a): full torque at low speed, then limited by power, zero at 25 km/h.
motor_peak_torque_Nm: 18.0    # 300 W rated / 600 W peak motor; 18 N m at the 0.108 m wheel gives
                              # about 1.8 m/s^2 for scooter + 76 kg rider from rest.
motor_peak_power_W: 500.0     # below the 600 W peak (controller and battery limit); reaches the
                              # cut-off within the paper's 15 s acceleration phase (about 7 s).
cutoff_speed_kmh: 25.0        # legal assistance limit (German eKFV, EN 17128), paper section 2.3.
fade_kmh: 1.5                 # linear torque fade below the cut-off, so the speed settles at it.
speedometer_radius_m: 0.104   # loaded tyre radius at nominal load (0.108 m minus about 4 mm),
                              # what the controller uses to turn wheel speed into road speed.

# Braking (Fig. 3b): one lever S_b; motor braking at the front and disc at the rear are
# proportional to it and to each other.
front_brake_torque_Nm: 10.0   # E-ABS motor braking at S_b = 1 (a third of the disc torque).
rear_brake_torque_Nm: 30.0    # disc at S_b = 1. With the rider's high centre of mass the rear
                              # wheel locks above about 21 N m here (heavy braking locks, as the
                              # paper observes); 15 N m at S_b = 0.5 stays below (no lock).
