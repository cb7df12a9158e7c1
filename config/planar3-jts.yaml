# The dissertation's planar 3-DoF arm (planar3.yaml) with a joint torque sensor in each joint:
# a strain-gauge sensor on the link side of each gear, its amplifier's ±10 V output wired to
# the EPOS4's analog input 1 (0x3160:01 [mV], mapped into TPDO1), 10 N·m/V (full scale
# ±100 N·m). The CDI runs on τ_ext from the sensors (docs/cdi.md, "Joint torque sensor").
robot: planar3
bus: {interface: virtual, channel: safehrc, bitrate: 1000000, fd: false}
joints:
  - {name: j1, node_id: 1, counts_per_rev: 2000, gear_ratio: 100, rated_torque_nm: 0.513, torque_limit_nm: 60}
  - {name: j2, node_id: 2, counts_per_rev: 2000, gear_ratio: 100, rated_torque_nm: 0.513, torque_limit_nm: 60}
  - {name: j3, node_id: 3, counts_per_rev: 2000, gear_ratio: 100, rated_torque_nm: 0.513, torque_limit_nm: 60}
# spin_us / read_poll: the cycle busy-waits the last 200 µs to each deadline and polls for the
# TPDOs (wake latency ≈ 0; ≈ 2.8× fewer overruns here, README "How the cycle works"); ≈ 40 % of
# the cycle's core, so give the daemon an isolated one (systemd/README.md, CPUAffinity)
loop: {rate_hz: 1000, clock: realtime, sync: loop, read_deadline_us: 700, spin_us: 200,
       read_poll: true}
realtime: {priority: 80, cpu_affinity: [], lock_memory: true, freeze_gc: true, enforce: false}
drives:
  dcf: vendor/maxon/epos4_50_15_node1.dcf
  heartbeat_ms: 100
  torque_sensor: {enabled: true, index: 0x3160, subindex: 1, nm_per_volt: [10, 10, 10]}
observer:                                         # SPEC §2; designed for T = 1 ms (estimation/ismo.py)
  kind: ismo                                      # or momentum (baseline), finite_difference
  velocity_filter_s: 0.005                        # finite_difference / momentum's q̇ filter
  ismo: {epsilon_s: 190, rho_s: 240, alpha_s: 10, gamma1: 112, gamma2: 60,
         delta_e: 0.2, delta_s: 0.4, delta_u: 1.0, tau_f_s: 0.010,
         discretization: implicit, equivalent_control: injection, feedback: true,
         step_band_rad_s2: 3.0, step_tau_s: 0.001, step_lead: 1.0,
         step_capture_band_rad_s2: 6.0, step_capture_tau_s: 0.02,
         smooth_band_rad_s2: 0.2, smooth_tau_s: 0.02, smooth_trend_tau_s: 0.1,
         initial: measured}
  momentum: {k_o: 100, velocity: filtered_difference}
  friction: {coulomb_nm: [], viscous_nms: []}     # F̂ (identified), empty = none
controller:                                       # SPEC §4: adaptive super-twisting (5.28)
  kind: super_twisting                            # or pd (3.44), smc, cbf_pd (baselines)
  kp: 200                                         # pd: K_P = 200 I, K_D = 36 I (3.44)
  kd: 36
  super_twisting: {c: 50, alpha: 2, rho: 50, sigma0: 0.2, kappa: 0.01,   # Sec. 5.5
                   gamma_initial: 5, gamma_min: 1.0, sqrt_layer: 0.01,
                   anti_windup: true, feedforward_tau_ext: true}
constraints:
  band: 0.15                                      # smooth hand-over inside the safe set
  linear:                                         # Sec. 5.5: -3 <= q1 + q2 + q3 <= 3
    - {omega: [1, 1, 1], bias: -3.0, margin: 0.1}
    - {omega: [-1, -1, -1], bias: -3.0, margin: 0.1}
task:                                             # Sec. 3.4: q_d = (1 + sin(π/3 t − π/6)) k_pos
  segments:
    - {from_s: 0, to_s: 1000000, offset: [0.5, 0.8, 0.2], amplitude: [0.5, 0.8, 0.2],
       omega_rad_s: 1.0471976, phase_rad: -0.5235988, t_ref_s: 0}
supervisor: {tpdo_hold_cycles: 3, overrun_limit: 20}
cdi:                                              # SPEC §3: trained by `safehrc train` (README)
  enabled: true
  model: config/cdi_model_sensor.npz
  signal: sensor                                  # τ_ext from the joint torque sensors
  rule: vote                                      # Algorithm 1 over the last s predictions
  s: 5                                            # (the dissertation's 5, 4/2; s = 10, 8/4
  collision_votes: 4                              # and bayes measured no better on the tuning
  contact_votes: 2                                # replays, README "CDI")
  gate: true                                      # classify only above free motion's τ̂_d level
reaction:                                         # SPEC §3 reaction modes (control/reaction.py)
  collision: stop                                 # hold the position at detection until a reset
  contact: compliant                              # admittance (3.50), K_p = K_d = 50
  admittance_kp: 50
  admittance_kd: 50
  release_s: 0.5                                  # free this long: the contact is over
  return_s: 1.0
