# vinespray row file: the small two-segment example row of the row-file format description.
# x [m] along the row, lower/upper [m] foliage boundaries above the ground.
name: demo-row            # optional, free text
segments:                 # required, at least one; stretches of vines, in order along the row
  - x:     [0.0, 0.6, 1.2, 1.8]        # strictly increasing, >= 0, at least 2 points
    lower: [0.50, 0.45, 0.45, 0.50]    # lower foliage boundary
    upper: [1.20, 1.45, 1.60, 1.30]    # upper foliage boundary, > lower at every point
  - x:     [3.2, 3.8, 4.4]
    lower: [0.50, 0.50, 0.50]
    upper: [1.00, 1.10, 1.00]
