# Dissertation Sec. 5.5 (SPEC §4): the planar 3-DoF arm, 70 s at 1 kHz from rest at q = 0,
#   q_d = 0 for t ≤ 3 and t > 67;  (1 − cos(π/8 (t−3))) q0 on (3, 11] and (59, 67];
#         −2 cos(π/8 (t−3)) q0 on (11, 59];   q0 = [1.5, 0.6, 0.9]
# in the task's sine form (cos x = −sin(x − π/2)); q_d, q̇_d are continuous at 11, 59, 67.
# Plus square pushes of 5–10 N·m while the reference is held at the boundary.
# The constraint −3 ≤ q1+q2+q3 ≤ 3 (margin 0.1) is the daemon config's (config/planar3.yaml).
name: control-sec55-push
duration_s: 70.0
seed: 0
plant:
  robot: planar3
  initial: {q: [0, 0, 0], dq: [0, 0, 0]}
  friction: {coulomb_nm: [0, 0, 0], viscous_nms: [0, 0, 0]}
  model_error: {inertia_scale: 1.0}
  substeps: 1
task:
  segments:
    - {from_s: 3, to_s: 11, offset: [1.5, 0.6, 0.9], amplitude: [1.5, 0.6, 0.9],
       omega_rad_s: 0.39269908169872414, phase_rad: -1.5707963267948966, t_ref_s: 3}
    - {from_s: 11, to_s: 59, offset: [0, 0, 0], amplitude: [3.0, 1.2, 1.8],
       omega_rad_s: 0.39269908169872414, phase_rad: -1.5707963267948966, t_ref_s: 3}
    - {from_s: 59, to_s: 67, offset: [1.5, 0.6, 0.9], amplitude: [1.5, 0.6, 0.9],
       omega_rad_s: 0.39269908169872414, phase_rad: -1.5707963267948966, t_ref_s: 3}
    - {from_s: 67, to_s: 70, offset: [0, 0, 0], amplitude: [0, 0, 0]}
disturbances:                           # square pushes of 5–10 N·m while q_r is held on ∂S
  - {kind: square, start_s: 9.0, duration_s: 1.0, joint_nm: [10, 10, 10]}     # into q1+q2+q3 ≤ 3
  - {kind: square, start_s: 18.5, duration_s: 1.0, joint_nm: [-10, -10, -10]} # into −3 ≤ q1+q2+q3
  - {kind: square, start_s: 26.0, duration_s: 1.5, joint_nm: [5, 8, 5]}
  - {kind: square, start_s: 34.0, duration_s: 1.5, joint_nm: [-8, -5, -5]}
  - {kind: square, start_s: 42.0, duration_s: 0.5, joint_nm: [-10, -10, -10]} # away from ∂S
  - {kind: square, start_s: 51.0, duration_s: 1.0, joint_nm: [-5, -10, -10]}
