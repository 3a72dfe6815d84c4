# robot_cal_tools' 10 x 10 dot card (data/robot_cal_tools/test_set_10x10): dark dots on white,
# spacing 0.0254 m (the set's target.yaml), small dot diameter half the spacing. One
# double-size dot at a corner marks the origin; vps_analysis.handeye_data orients by it
# (our row 9, col 0) and leaves it out of the fit.
rows: 10
cols: 10
pitch: 0.0254    # m
radius: 0.00635  # m
polarity: dark
