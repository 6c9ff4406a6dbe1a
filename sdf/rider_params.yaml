# Rider parameters (Vella, Digo, Vigliani, Multibody Syst Dyn 2026, Appendix B).
# Loaded by scooter_drake.models.rider_geometry.load_rider_params(); joint names and the
# positive sense of every DoF: docs/rider-model.md and the comments in sdf/rider.sdf.
total_mass_kg: 76.0

# Table 5, initial/equilibrium joint angles [deg], same values on both sides (the left-side
# axes are mirrored, so a value means the same anatomical motion on both sides).
# q_x -> *_flexion (wrist: *_deviation), q_y -> *_abduction / *_lateral_flexion /
# elbow *_rotation / wrist *_flexion, q_z -> *_rotation.
reference_posture_deg:
  ankle_flexion: 0.6        # q_x, + = dorsiflexion
  ankle_abduction: 0.0      # q_y
  ankle_rotation: 0.0       # q_z
  knee_flexion: -1.0        # q_x, + = extension: -1 deg is 1 deg of knee flexion
  hip_flexion: 1.0          # q_x, + = flexion
  hip_abduction: 0.0        # q_y
  hip_rotation: 0.0         # q_z
  neck_flexion: 0.0         # q_x
  neck_lateral_flexion: 0.0 # q_y
  neck_rotation: 0.0        # q_z
  shoulder_flexion: 31.8    # q_x, + = flexion
  shoulder_abduction: 0.0   # q_y
  shoulder_rotation: -29.6  # q_z, + = internal: 29.6 deg of external rotation
  elbow_flexion: 18.2       # q_x, + = flexion
  elbow_rotation: 61.3      # q_y, rotation about the forearm axis, + = supination
  wrist_deviation: -7.9     # q_x, rotation about the lateral axis of the neutral pose
  wrist_flexion: 40.9       # q_y, rotation about the antero-posterior axis of the neutral pose
  lumbar_flexion: 0.0       # only sdf/rider_lumbar.sdf (not in Table 5: the paper's rigid trunk)

# Table 5 "Grip": the hand-handlebar revolute (not a rider DoF; y axis of frames *_grip) [deg]
grip_angle_deg: 16.7

# PD gains of D_ij = p (q - q0) + d qdot (Eq. 2, applied with the restoring sign by the
# controller). kp [N m/rad], kd [N m s/rad].
# Table 6: ankle, knee, hip flexion and the three shoulder DoFs (the only ones the paper tunes).
# Every other DoF ("default"): kp = I w^2, kd = 2 zeta I w with f = 2 Hz, zeta = 0.7, where I
# is the diagonal of the mass matrix of the standalone rider at the Table 5 posture (inertia of
# the distal chain about the DoF axis, other joints locked), rounded; see docs/rider-model.md.
gains:
  neck_flexion: {kp: 9.8, kd: 1.1, source: "default 2 Hz, zeta 0.7, I = 0.0623 kg m^2"}
  neck_lateral_flexion: {kp: 9.8, kd: 1.1, source: "default 2 Hz, zeta 0.7, I = 0.0623 kg m^2"}
  neck_rotation: {kp: 1.7, kd: 0.19, source: "default 2 Hz, zeta 0.7, I = 0.0106 kg m^2"}
  right_hip_flexion: {kp: 1.088, kd: 0.031, source: "Table 6"}
  right_hip_abduction: {kp: 590, kd: 66, source: "default 2 Hz, zeta 0.7, I = 3.76 kg m^2"}
  right_hip_rotation: {kp: 8.5, kd: 0.95, source: "default 2 Hz, zeta 0.7, I = 0.0537 kg m^2"}
  right_knee_flexion: {kp: 19.278, kd: 0.006, source: "Table 6"}
  right_ankle_flexion: {kp: 2.161, kd: 0.028, source: "Table 6"}
  right_ankle_abduction: {kp: 3.5, kd: 0.39, source: "default 2 Hz, zeta 0.7, I = 0.0221 kg m^2"}
  right_ankle_rotation: {kp: 5.7, kd: 0.63, source: "default 2 Hz, zeta 0.7, I = 0.0358 kg m^2"}
  right_shoulder_flexion: {kp: 1.633, kd: 0.013, source: "Table 6"}
  right_shoulder_abduction: {kp: 21.274, kd: 0.18, source: "Table 6"}
  right_shoulder_rotation: {kp: 2.93, kd: 0.193, source: "Table 6"}
  right_elbow_flexion: {kp: 4.2, kd: 0.47, source: "default 2 Hz, zeta 0.7, I = 0.0266 kg m^2"}
  right_elbow_rotation: {kp: 0.13, kd: 0.015, source: "default 2 Hz, zeta 0.7, I = 0.000836 kg m^2"}
  right_wrist_deviation: {kp: 0.044, kd: 0.005, source: "default 2 Hz, zeta 0.7, I = 0.000282 kg m^2"}
  right_wrist_flexion: {kp: 0.058, kd: 0.0064, source: "default 2 Hz, zeta 0.7, I = 0.000365 kg m^2"}
  left_hip_flexion: {kp: 1.088, kd: 0.031, source: "Table 6"}
  left_hip_abduction: {kp: 590, kd: 66, source: "default 2 Hz, zeta 0.7, I = 3.76 kg m^2"}
  left_hip_rotation: {kp: 8.5, kd: 0.95, source: "default 2 Hz, zeta 0.7, I = 0.0537 kg m^2"}
  left_knee_flexion: {kp: 19.278, kd: 0.006, source: "Table 6"}
  left_ankle_flexion: {kp: 2.161, kd: 0.028, source: "Table 6"}
  left_ankle_abduction: {kp: 3.5, kd: 0.39, source: "default 2 Hz, zeta 0.7, I = 0.0221 kg m^2"}
  left_ankle_rotation: {kp: 5.7, kd: 0.63, source: "default 2 Hz, zeta 0.7, I = 0.0358 kg m^2"}
  left_shoulder_flexion: {kp: 1.633, kd: 0.013, source: "Table 6"}
  left_shoulder_abduction: {kp: 21.274, kd: 0.18, source: "Table 6"}
  left_shoulder_rotation: {kp: 2.93, kd: 0.193, source: "Table 6"}
  left_elbow_flexion: {kp: 4.2, kd: 0.47, source: "default 2 Hz, zeta 0.7, I = 0.0266 kg m^2"}
  left_elbow_rotation: {kp: 0.13, kd: 0.015, source: "default 2 Hz, zeta 0.7, I = 0.000836 kg m^2"}
  left_wrist_deviation: {kp: 0.044, kd: 0.005, source: "default 2 Hz, zeta 0.7, I = 0.000282 kg m^2"}
  left_wrist_flexion: {kp: 0.058, kd: 0.0064, source: "default 2 Hz, zeta 0.7, I = 0.000365 kg m^2"}
  # only in sdf/rider_lumbar.sdf; I = the upper body (trunk, head, arms, 41.0 kg, CoM 0.27 m
  # above the joint) about the lumbar axis at the Table 5 posture, not the mass-matrix diagonal
  # (with the upper trunk as the floating base that would be the pelvis and legs)
  lumbar_flexion: {kp: 780, kd: 87, source: "default 2 Hz, zeta 0.7, I = 4.94 kg m^2 (upper body)"}
