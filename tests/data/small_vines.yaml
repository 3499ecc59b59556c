# Small vines (0.6-0.8 m long, thin young bands): benchmarks/dose_targets.py small_vines_a (seed 101).
version: 1
name: small_vines_a (small, generated, seed 101)
segments:
- x: [0.58, 0.92, 1.25]
  lower: [0.57, 0.57, 0.57]
  upper: [0.94, 1.02, 0.94]
- x: [2.32, 2.68, 3.04]
  lower: [0.62, 0.62, 0.62]
  upper: [0.94, 1.02, 0.94]
- x: [3.82, 4.21, 4.6]
  lower: [0.55, 0.55, 0.55]
  upper: [0.94, 1.02, 0.94]
- x: [5.72, 6.06, 6.39]
  lower: [0.61, 0.61, 0.61]
  upper: [0.92, 1.0, 0.92]
