# BoofCV's CIRCLE_HEXAGONAL target (data/boofcv/circle_hexagonal_calib): numRows 24, numCols 28,
# shapeSize 1.0, shapeDistance 1.2 (read as cm). 336 dark circles on white paper. Our row r is
# BoofCV's row 23 - r (BoofCV's y is up); README "Target file" gives the layout.
rows: 24
cols: 28
grid: hexagonal
pitch: 0.012
radius: 0.005
polarity: dark
