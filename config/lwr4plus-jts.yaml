# The 7-DoF LWR4+ (lwr4plus.yaml) with its joint torque sensors: the LWR4+ has a strain-gauge
# sensor on the link side of each gear; here each one's amplifier (±10 V) is wired to its
# EPOS4's analog input 1 (0x3160:01 [mV], mapped into TPDO1), 20 N·m/V on joints 1–2 (full
# scale ±200 N·m), 10 on 3–4 (±100), 5 on 5–7 (±50): each above its joint's torque limit.
# The CDI runs on τ_ext from the sensors (docs/cdi.md, "Joint torque sensor").
# A 7-DoF KUKA LWR4+-like arm (config/robots/lwr4plus.urdf, Gaz et al. 2016 inertials) on
# EPOS4 drives with 1:160 harmonic drive gears and 2000-count encoders (docs/control.md, "Drive
# trains": motors, gears, sources). Joints 1–4: maxon EC 90 flat (the DCF's motor: 0.513 N·m
# rated) + CSG-25; 5–7: maxon EC 45 flat 70 W (0.128 N·m) + CSG-20. rotor_inertia_kgm2 is
# rotor + wave generator (motor side); × 160² it is the joint's armature (8.89 / 0.957 kg·m²).
# torque_limit_nm = min(the current limit 0x3001:02 = 2 × nominal current: 2 × rated × 160,
# the LWR4+'s maximum joint torque, the URDF's effort). 7 drives at 1 kHz exceed one 1 Mbit/s
# bus (DESIGN.md, bus-load budget) and 4 break its 80 % budget: joints 1–3 on one channel
# (68.5 %), 4–5 on a second and 6–7 on a third (47.5 % each).
robot: {urdf: robots/lwr4plus.urdf}
bus: {interface: virtual, channel: safehrc-a, bitrate: 1000000, fd: false}
joints:
  - {name: j1, node_id: 1, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.513, torque_limit_nm: 164.16, rotor_inertia_kgm2: 3.473e-4}
  - {name: j2, node_id: 2, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.513, torque_limit_nm: 164.16, rotor_inertia_kgm2: 3.473e-4}
  - {name: j3, node_id: 3, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.513, torque_limit_nm: 100, rotor_inertia_kgm2: 3.473e-4}
  - {name: j4, node_id: 4, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.513, torque_limit_nm: 100, rotor_inertia_kgm2: 3.473e-4, channel: safehrc-b}
  - {name: j5, node_id: 5, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.128, torque_limit_nm: 40.96, rotor_inertia_kgm2: 3.74e-5, channel: safehrc-b}
  - {name: j6, node_id: 6, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.128, torque_limit_nm: 38, rotor_inertia_kgm2: 3.74e-5, channel: safehrc-c}
  - {name: j7, node_id: 7, counts_per_rev: 2000, gear_ratio: 160, rated_torque_nm: 0.128, torque_limit_nm: 38, rotor_inertia_kgm2: 3.74e-5, channel: safehrc-c}
# spin_us / read_poll: the cycle busy-waits the last 200 µs to each deadline and polls for the
# TPDOs (wake latency ≈ 0; ≈ 2.8× fewer overruns here, README "How the cycle works"); ≈ 40 % of
# the cycle's core, so give the daemon an isolated one (systemd/README.md, CPUAffinity)
loop: {rate_hz: 1000, clock: realtime, sync: loop, read_deadline_us: 700, spin_us: 200,
       read_poll: true}
realtime: {priority: 80, cpu_affinity: [], lock_memory: true, freeze_gc: true, enforce: false}
drives:
  dcf: vendor/maxon/epos4_50_15_node1.dcf
  heartbeat_ms: 100
  torque_sensor: {enabled: true, index: 0x3160, subindex: 1, nm_per_volt: [20, 20, 10, 10, 5, 5, 5]}
observer:
  kind: ismo
  friction:                                       # F̂: the drives' nominal gear friction (the
                                                  # URDF's <dynamics>; the plant's default)
    coulomb_nm: [3.3, 3.3, 3.3, 3.3, 0.82, 0.82, 0.82]
    viscous_nms: [1.7, 1.7, 1.5, 1.5, 0.23, 0.26, 0.26]
controller:                                       # SPEC §4, Sec. 5.5 gains but α = 6 (α = 2 also
                                                  # holds this arm; α = 6 halves its tracking error)
  kind: super_twisting
  kp: 200
  kd: 36
  rate_limit_nm_per_cycle: 10.0
  super_twisting: {c: 50, alpha: 6, rho: 50, sigma0: 0.2, kappa: 0.01, gamma_initial: 5,
                   anti_windup: true, feedforward_tau_ext: true}
constraints:
  linear:                                         # the URDF's position limits, 0.05 rad inside:
                                                  # q_j ≤ upper_j and −q_j ≤ −lower_j (also in
                                                  # COMPLIANT: a push never takes a joint past them)
    - {omega: [1, 0, 0, 0, 0, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [-1, 0, 0, 0, 0, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 1, 0, 0, 0, 0, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, -1, 0, 0, 0, 0, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, 0, 1, 0, 0, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 0, -1, 0, 0, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 0, 0, 1, 0, 0, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, 0, 0, -1, 0, 0, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, 0, 0, 0, 1, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 0, 0, 0, -1, 0, 0], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 0, 0, 0, 0, 1, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, 0, 0, 0, 0, -1, 0], bias: -2.094395102, margin: 0.05}
    - {omega: [0, 0, 0, 0, 0, 0, 1], bias: -2.967059728, margin: 0.05}
    - {omega: [0, 0, 0, 0, 0, 0, -1], bias: -2.967059728, margin: 0.05}
  cartesian:                                      # a table top at z = 0.35 m: flange z ≥ 0.35 m
    - {link: flange, normal: [0, 0, -1], offset: -0.35, margin: 0.02}
  cartesian_band: 0.02
  cartesian_iterations: 1                       # warm-started from the last q_r: one step per cycle
task:                                             # hold the start pose (scenarios give the task)
  segments:
    - {from_s: 0, to_s: 1000000, offset: [0, 0.5, 0, -1.2, 0, 0.8, 0],
       amplitude: [0, 0, 0, 0, 0, 0, 0]}
cdi:                                              # SPEC §3: trained by `safehrc train` (docs/cdi.md)
  enabled: true
  model: config/cdi_model_lwr4plus_sensor.npz
  signal: sensor                                  # τ_ext from the joint torque sensors
  rule: vote                                      # Algorithm 1 over the last s predictions
  s: 5
  collision_votes: 4
  contact_votes: 2
  gate: true                                      # classify only above free motion's τ̂_d level
reaction:                                         # SPEC §3 reaction modes (control/reaction.py)
  collision: stop                                 # hold the position at detection until a reset
  contact: compliant                              # admittance (3.50)
  admittance_kp: 50
  admittance_kd: 50
  release_s: 0.5                                  # free this long: the contact is over
  return_s: 1.0
supervisor: {tpdo_hold_cycles: 3, overrun_limit: 20}
