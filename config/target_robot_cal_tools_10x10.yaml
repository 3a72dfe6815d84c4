# robot_cal_tools' "modified circle grid" (data/robot_cal_tools/test_set_10x10): 10 x 10 dark
# dots on a white card, 25.4 mm apart (the set's target.yaml), small dots of half the spacing
# in diameter, and one double-size dot at the origin. robot_cal_tools counts rows from the
# bottom (its y is up); we count from the top, so its origin dot is our row 9, column 0. It is
# a marker: it fixes the labelling (any roll) and is never a feature. The one file for this
# card: calibrate, extract, pose and handeye (vps_analysis.handeye_data orients the OpenCV
# detections by the same marker) all read it.
rows: 10
cols: 10
pitch: 0.0254    # m
radius: 0.00635  # m
polarity: dark
markers:
  - {row: 9, col: 0, radius: 0.0127}
