# The 7-DoF demo (`make demo`): the LWR4+ (config/lwr4plus.yaml: three CAN buses, a table plane
# at z = 0.35 m, the CDI on the encoder-only estimate) on the plane task of
# control-lwr4plus-plane.yaml — joint 1 swings, the flange is lowered toward the table and the
# reference is shaped onto the plane — with
#  - 4.0 s: a person guides the arm by its forearm (an intentional contact: 60 N on link 5,
#    1.5 s, below ISO/TS 15066's 140 N for the lower arm): the CDI identifies it, the arm turns
#    compliant, the task waits, then resumes;
#  - 12.0 s: an accidental collision of the tool with a person's hand (a 0.1 s impact, 200 N,
#    below the transient limit 2 × 140 N): the CDI identifies it, the arm stops and holds;
#  - 14.0 s: an operator's reset (HMAC-signed): the task continues from where it stopped.
# The plant has the drives' rotor inertia and gear friction (config, URDF).
name: showcase-lwr4plus
duration_s: 20.0
seed: 0
plant:
  robot: {urdf: ../robots/lwr4plus.urdf}
  initial: {q: [0, 0.5, 0, -1.2, 0, 0.8, 0], dq: [0, 0, 0, 0, 0, 0, 0]}
  substeps: 1
task:                                   # q_d = offset − amplitude cos(2π/8 t)
  segments:
    - {from_s: 0, to_s: 1000, offset: [0.4, 0.8, 0, -1.05, 0, 0.8, 0],
       amplitude: [0.4, 0.3, 0, 0.15, 0, 0, 0],
       omega_rad_s: 0.7853981633974483, phase_rad: -1.5707963267948966, t_ref_s: 0}
disturbances:
  - {kind: contact, at_s: 4.0, duration_s: 1.5, link: 4, point_m: [0, 0.06, 0.2],
     force_n: [0, -60, 0], region: lower_arm}
  - {kind: collision, at_s: 12.0, duration_s: 0.1, link: 6, point_m: [0, 0, 0.1],
     force_n: [200, 0, 0], region: hand}
operator:
  - {at_s: 14.0, command: reset}
