# vinespray row file: a vineyard row like the one sprayed in the paper's field experiment
# (its Figure 9): six vines of different heights and shapes, 0.6-1.2 m gaps between them,
# 14.8 m of row starting 0.5 m ahead of the robot. The fourth vine is the tallest (upper
# boundary 1.70 m), where the base has to slow down. Foliage stays within 0.36-1.70 m, inside
# the arm's spray heights (about 0.25-1.75 m).
# x [m] along the row, lower/upper [m] foliage boundaries above the ground.
version: 1
name: paper-row
segments:
  - x:     [0.50, 0.95, 1.40, 1.85, 2.30]     # vine 1: medium, rounded
    lower: [0.55, 0.48, 0.45, 0.47, 0.55]
    upper: [1.05, 1.30, 1.42, 1.35, 1.15]
  - x:     [3.10, 3.60, 4.20, 4.80, 5.30]     # vine 2: tall, wide
    lower: [0.50, 0.42, 0.40, 0.44, 0.52]
    upper: [1.20, 1.50, 1.58, 1.46, 1.25]
  - x:     [6.50, 7.00, 7.50, 7.90]           # vine 3: small and low, young vine
    lower: [0.60, 0.55, 0.55, 0.62]
    upper: [0.95, 1.10, 1.08, 0.92]
  - x:     [8.50, 9.00, 9.50, 10.10, 10.70]   # vine 4: the tallest
    lower: [0.45, 0.38, 0.36, 0.40, 0.50]
    upper: [1.35, 1.62, 1.70, 1.66, 1.40]
  - x:     [11.70, 12.20, 12.70, 13.10]       # vine 5: medium, leaning to the left
    lower: [0.50, 0.46, 0.48, 0.55]
    upper: [1.15, 1.35, 1.30, 1.10]
  - x:     [13.80, 14.30, 14.80, 15.30]       # vine 6: medium, thinning at the end
    lower: [0.52, 0.45, 0.47, 0.58]
    upper: [1.10, 1.28, 1.22, 1.00]
