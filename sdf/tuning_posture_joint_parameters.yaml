# Joint-specific posture parameters of the rider (scooter_drake/rider.py, extra_stiffness()):
# the extra stiffness added to the Table 6 / default gains on each sagittal leg DoF separately
# (model.rider_extra_stiffness_by_joint_Nm_per_rad, both sides), on the arms (every shoulder,
# elbow and wrist DoF, the group value) with elbow flexion separately, and the damping time scale
# of all of them (d_extra = k_extra x time). Defaults: 200 (legs), 250 (arms), 0.015 s. Used by
# experiments/paper_peaks.py, which searches in log scale between the bounds (every lower bound
# is > 0); the bounds span a factor 40 around the defaults.
parameters:
  - {name: ankle_extra_stiffness, path: model.rider_extra_stiffness_by_joint_Nm_per_rad.ankle_flexion, lower: 30.0, upper: 1200.0, initial: 200.0, unit: N m/rad}
  - {name: knee_extra_stiffness, path: model.rider_extra_stiffness_by_joint_Nm_per_rad.knee_flexion, lower: 30.0, upper: 1200.0, initial: 200.0, unit: N m/rad}
  - {name: hip_extra_stiffness, path: model.rider_extra_stiffness_by_joint_Nm_per_rad.hip_flexion, lower: 30.0, upper: 1200.0, initial: 200.0, unit: N m/rad}
  - {name: arm_extra_stiffness, path: model.rider_arm_extra_stiffness_Nm_per_rad, lower: 30.0, upper: 1200.0, initial: 250.0, unit: N m/rad}
  - {name: elbow_extra_stiffness, path: model.rider_extra_stiffness_by_joint_Nm_per_rad.elbow_flexion, lower: 30.0, upper: 1200.0, initial: 250.0, unit: N m/rad}
  - {name: extra_damping_time, path: model.rider_extra_damping_s, lower: 0.002, upper: 0.1, initial: 0.015, unit: s}
