# The 7-DoF LWR4+ (config/lwr4plus.yaml) with random collisions and contacts for its CDI: a
# slow reaching motion of joints 1, 2, 4 and 6 above the table plane, and spatial interactions
# (sim_plant/contacts.py): 3-D forces at points on links 3–7 and at the end effector (a tool),
# sized by ISO/TS 15066's body-region limits and bounded by the joints' torque limits, or
# joint-space torques sized to each joint's limit. Gear friction and rotor inertia: the
# drives' (no plant.friction here). With the shipped config's CDI and reactions on, the first
# collision stops the arm until a reset; for the CDI's figures over every event see
# `safehrc bench cdi --config config/lwr4plus.yaml` (reactions report only).
name: cdi-lwr4plus
duration_s: 60.0
seed: 24
plant:
  initial: {q: [0, 0.5, 0, -1.2, 0, 0.8, 0], dq: [0, 0, 0, 0, 0, 0, 0]}
  substeps: 1
task:                                   # q_d = offset + amplitude sin(ω t + phase)
  segments:
    - {from_s: 0, to_s: 60, offset: [0, 0.5, 0, -1.2, 0, 0.8, 0],
       amplitude: [0.6, 0.2, 0, 0.3, 0, 0.4, 0],
       omega_rad_s: 0.6283185307179586, phase_rad: 0, t_ref_s: 0}
disturbances:
  - {kind: interactions, rate_per_min: 20, collision_share: 0.5, seed: 7777, start_s: 2.0}
