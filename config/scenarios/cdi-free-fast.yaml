# CDI false alarms (issue 4): 10 min of free motion, fast, near the torque limits (joint 1 peaks
# at ≈ 70 % of its 60 N·m: ω = 8 rad/s on this amplitude, inverse dynamics of planar3), with
# friction and inertia error in the plant. No interaction: every non-free decision is a false
# alarm.
name: cdi-free-fast
duration_s: 600.0
seed: 1002
plant:
  initial: {q: [0.4337, 0.1053, 0.0558], dq: [4.4211, -3.6842, 2.9474]}   # q_d(0), q̇_d(0)
  friction: {coulomb_nm: [0.2, 0.1, 0.05], viscous_nms: [0.1, 0.08, 0.04]}
  model_error: {inertia_scale: 0.98}
  substeps: 1
task:
  segments:
    - {from_s: 0, to_s: 610, offset: [0.2, 0.3, -0.1], amplitude: [0.6, -0.5, 0.4],
       omega_rad_s: 8.0, phase_rad: 0.4, t_ref_s: 0}
