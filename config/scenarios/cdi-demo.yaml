# CDI demo: explicit collisions and contacts (joint torques and Cartesian forces), then a random
# labelled sequence (sim_plant/interactions.py), on the Sec. 3.4 sinusoid.
name: cdi-demo
duration_s: 30.0
seed: 0
plant:
  initial: {q: [0.25, 0.4, 0.1], dq: [0.45, 0.73, 0.18]}
  friction: {coulomb_nm: [0.2, 0.1, 0.05], viscous_nms: [0.1, 0.05, 0.02]}
  substeps: 1
disturbances:
  - {kind: collision, at_s: 3.0, peak_nm: [0, 8, 4], duration_s: 0.12}
  - {kind: collision, at_s: 4.5, duration_s: 0.06, link: 2, force_n: [20, -10], shape: impact, rebound: -0.4}
  - {kind: contact, at_s: 6.0, peak_nm: [0, 3, 2], duration_s: 0.8}
  - {kind: contact, at_s: 8.0, duration_s: 1.2, link: 1, point: mid, force_n: [0, 15], shape: push, tremor: 0.1}
  - {kind: interactions, rate_per_min: 15, collision_share: 0.5, seed: 3, start_s: 10.0}
