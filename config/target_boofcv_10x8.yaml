# BoofCV's printed calibration target (data/boofcv/circle_regular_calib):
# black circles of 1.5 cm diameter on white paper, 10 columns x 8 rows, 2.5 cm apart.
rows: 8
cols: 10
pitch: 0.025
radius: 0.0075
polarity: dark
