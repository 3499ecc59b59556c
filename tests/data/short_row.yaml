# vinespray test row: two small vines with a 0.6 m gap, 2.5 m from the first to the last point.
# A fixture of the test suite (fast to simulate), not one of the example rows in examples/rows.
# x [m] along the row, lower/upper [m] foliage boundaries above the ground.
version: 1
name: short-row
segments:
  - x:     [0.30, 0.80, 1.30]
    lower: [0.55, 0.50, 0.55]
    upper: [1.10, 1.30, 1.15]
  - x:     [1.90, 2.40, 2.80]
    lower: [0.50, 0.48, 0.55]
    upper: [1.00, 1.20, 1.05]
