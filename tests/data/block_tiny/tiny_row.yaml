# vinespray test row: one small vine, 2.0 m (a fixture of the mission tests).
version: 1
name: tiny-row
segments:
  - x:     [0.30, 0.80, 1.30, 2.00]
    lower: [0.55, 0.50, 0.50, 0.55]
    upper: [1.00, 1.15, 1.10, 0.95]
