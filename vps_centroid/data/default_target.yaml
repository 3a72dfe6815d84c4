# The seed paper's target: 6 x 6 light circles on a dark plate (section 2).
# Pitch and radius are ours: radius 15 px at 0.5 m with f = 800 px.
rows: 6
cols: 6
pitch: 0.025      # m, centre to centre
radius: 0.0094    # m
polarity: bright  # bright circles on a dark plate
