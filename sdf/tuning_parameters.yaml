# Decision variables of the rider tuning (Vella et al. 2026, section 3.2): proportional and
# derivative gains of ankle, knee and hip flexion/extension and of shoulder flexion/extension,
# abduction/adduction and intra/extra rotation, both sides alike (12 variables).
# Lower bounds keep the gains positive; upper bounds keep the joints mobile (well above every
# Table 6 value: the paper reports its optimum "well within the feasible range").
# Loaded by scooter_drake.parameters.ParameterSet.from_yaml.
parameters:
  - {name: ankle_flexion_p, path: model.rider_gains.ankle_flexion.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: ankle_flexion_d, path: model.rider_gains.ankle_flexion.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
  - {name: knee_flexion_p, path: model.rider_gains.knee_flexion.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: knee_flexion_d, path: model.rider_gains.knee_flexion.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
  - {name: hip_flexion_p, path: model.rider_gains.hip_flexion.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: hip_flexion_d, path: model.rider_gains.hip_flexion.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
  - {name: shoulder_flexion_p, path: model.rider_gains.shoulder_flexion.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: shoulder_flexion_d, path: model.rider_gains.shoulder_flexion.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
  - {name: shoulder_abduction_p, path: model.rider_gains.shoulder_abduction.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: shoulder_abduction_d, path: model.rider_gains.shoulder_abduction.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
  - {name: shoulder_rotation_p, path: model.rider_gains.shoulder_rotation.0, lower: 0.1, upper: 60.0, unit: N m/rad}
  - {name: shoulder_rotation_d, path: model.rider_gains.shoulder_rotation.1, lower: 0.001, upper: 1.0, unit: N m s/rad}
