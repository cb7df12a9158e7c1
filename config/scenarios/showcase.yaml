# The demo (`make demo`, issue 8): the whole product on the dissertation's 3-DoF arm.
#  - the task: the Sec. 3.4 reference q_d = (1 + sin(π/3 t − π/6)) k_pos, whose Σq_d reaches
#    3.0 rad at its peaks — beyond the hard constraint q1 + q2 + q3 ≤ 3 less the margin 0.1 of
#    config/planar3.yaml, so the reference is shaped into the safe set there (SPEC §4);
#  - 4.0 s: a person guides the arm (an intentional contact, a 1 s push): the CDI identifies
#    it, the arm turns compliant (admittance (3.50)), the task waits, then resumes smoothly;
#  - 10.5 s: an accidental collision (a 0.1 s impact): the CDI identifies it, the arm stops
#    and holds its position, latched;
#  - 12.5 s: an operator's reset (HMAC-signed, verified like a Zenoh command): the task
#    continues from where it stopped;
#  - a dropped TPDO now and then on node 2 (within the hold budget: held, counted, no fault).
# Plant: Coulomb + viscous friction; encoders quantised (2000 counts/rev behind 1:100).
name: showcase
duration_s: 16.0
seed: 0
plant:
  robot: planar3
  initial: {q: [0.25, 0.4, 0.1], dq: [0.45, 0.73, 0.18]}
  friction: {coulomb_nm: [0.2, 0.1, 0.05], viscous_nms: [0.1, 0.05, 0.02]}
  substeps: 4        # friction: first-order error in h, see sim_plant/dynamics.py, "Substeps"
task:
  segments:
    - {from_s: 0, to_s: 1000, offset: [0.5, 0.8, 0.2], amplitude: [0.5, 0.8, 0.2],
       omega_rad_s: 1.0471976, phase_rad: -0.5235988, t_ref_s: 0}
disturbances:
  - {kind: contact, at_s: 4.0, duration_s: 1.0, peak_nm: [0, 4, 3]}
  - {kind: collision, at_s: 10.5, duration_s: 0.1, peak_nm: [0, 10, 6]}
faults:
  - {kind: drop_tpdo, node: 2, start_s: 2.5, duration_s: 0.002}
  - {kind: drop_tpdo, node: 2, start_s: 14.0, duration_s: 0.002}
operator:
  - {at_s: 12.5, command: reset}
