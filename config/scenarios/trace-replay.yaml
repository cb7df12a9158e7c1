# A short run for bus traces (docs/traces.md): a contact, then a collision that stops the arm,
# on the Sec. 3.4 sinusoid; `safehrc sim --can-log` records it, `safehrc replay` plays it back.
name: trace-replay
duration_s: 2.5
seed: 0
plant:
  initial: {q: [0.25, 0.4, 0.1], dq: [0.45, 0.73, 0.18]}
  friction: {coulomb_nm: [0.2, 0.1, 0.05], viscous_nms: [0.1, 0.05, 0.02]}
  substeps: 1
disturbances:
  - {kind: contact, at_s: 0.5, peak_nm: [0, 3, 2], duration_s: 0.8}
  - {kind: collision, at_s: 1.8, peak_nm: [0, 8, 4], duration_s: 0.12}
