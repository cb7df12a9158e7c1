# Held-out CDI evaluation (issue 4; `safehrc bench cdi`): 10 min of motion with ≈ 200 random
# collisions and contacts from seeds that no training run uses (train_dataset.py draws
# training runs from other streams; this trajectory is not among its families' draws).
# More held-out runs: safehrc.train_dataset.eval_scenarios(config, seed, minutes).
# Run with `reaction: {collision: report}` (or operator resets) so the arm keeps its task.
name: cdi-eval
duration_s: 600.0
seed: 1001
plant:
  initial: {q: [0.6865, 0.1779, 0.0577], dq: [0.826, -0.6884, 0.5507]}   # q_d(0), q̇_d(0)
  friction: {coulomb_nm: [0.15, 0.1, 0.05], viscous_nms: [0.1, 0.08, 0.04]}
  model_error: {inertia_scale: 1.02}
  substeps: 1
task:
  segments:
    - {from_s: 0, to_s: 610, offset: [0.3, 0.5, -0.2], amplitude: [0.6, -0.5, 0.4],
       omega_rad_s: 1.8, phase_rad: 0.7, t_ref_s: 0}
disturbances:
  - {kind: interactions, rate_per_min: 20, collision_share: 0.5, seed: 1001, start_s: 2.0,
     min_gap_s: 0.6}
