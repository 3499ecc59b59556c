# A test fixture: one short vine whose foliage is only 0.05 m high in the middle, thinner than
# the strokes' turn offsets allow (the feasibility warning).
name: thin-band
segments:
  - x:     [0.3, 0.6, 0.9]
    lower: [0.60, 0.80, 0.60]
    upper: [1.10, 0.85, 1.10]
