# Posture-stiffness parameters of the rider (scooter_drake/rider.py): the stiffness added to the
# Table 6 gains so that the rider stands and rides (+ on ankle, knee, hip flexion; + on every
# shoulder, elbow, wrist DoF) and its damping time scale. The rider's braking response is
# sensitive to these (tuning_recovery.py measures it), unlike the small Table 6 gains.
parameters:
  - {name: leg_extra_stiffness, path: model.rider_extra_stiffness_Nm_per_rad, lower: 50.0, upper: 600.0, unit: N m/rad}
  - {name: arm_extra_stiffness, path: model.rider_arm_extra_stiffness_Nm_per_rad, lower: 50.0, upper: 600.0, unit: N m/rad}
  - {name: extra_damping_time, path: model.rider_extra_damping_s, lower: 0.002, upper: 0.1, unit: s}
