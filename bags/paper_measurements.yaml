# The seed paper's own measurements (summary statistics), for `vps_analysis gap --summary`.
# Source: seed/accuracy-of-locating-circular-features.md, sections 3.2.1, 3.2.2, 3.3, Table 1.
# Units: px (pixels), px^2 for area, images (frames) for periods and block sizes, s for time.
# Values quoted as the paper gives them; "about" values carry approx: true.
source: "Accuracy of Locating Circular Features Using Machine Vision, sections 3.2-3.3"
estimator: binary            # the paper thresholds midway and takes the first moment
fps: 15.0                    # "about 15 per second" (3.2.2)
gray_noise:                  # 3.2.1, Fig. 3: per-pixel std over 100 images in 30x30 regions
  regions_gray: [55, 135, 200, 245]
  sigma_gray_about: 1.0      # "generally about 1.0 ... or less, and tends to decrease as the intensity increases"
  approx: true
  min_contrast_gray: 61      # black plate vs light circles: "no less than 61 gray levels"
configurations:              # 3.2.2, stationary circle of radius about 15 px, binary centroid
  camera_sync:               # 3.2.2.1, Fig. 4a
    radius_px: 15
    std_x_px: 0.0187
    std_y_px: 0.0177
    std_area_px2: 1.128
    period_images: 75        # "about 75 images, or 5 seconds" (x and y; area less so)
    fig5a_amplitude_px: 0.03 # "amplitude of about 0.03" (DESIGN.md: most likely peak-to-peak)
    acf_significant_to_lag: 500
    n_images_acf: 10000
    runs: {count: 8, images_each: 1000}
  board_sync:                # 3.2.2.2, Fig. 4b
    radius_px: 15
    std_x_px: 0.0221
    std_y_px: 0.0076
    std_area_px2: 0.813
    period_images: null      # no periodicity; ACF slightly above 0.02 for lags <= 30
    acf_above_0p02_to_lag: 30
  external_sync:             # 3.2.2.3, Fig. 4c
    radius_px: 15
    std_x_px: 0.0202
    std_y_px: 0.0121
    std_area_px2: 1.078
    period_images: 150       # "small periodic correlation, period about 150 images, or 10 s"
  vcr:                       # 3.2.2.4, Fig. 4d (U-Matic VCR + TBC)
    std_x_px_about: 0.06
    drift_period_images: 10000   # 400 groups of 25 images, "approximately 12 minutes"
    dropout: {offset_y_px_about: -1.0, duration_s_about: 30}
    n_images: 25000
averaging:                   # Fig. 7 text: "reduced by about 30% or more by averaging 32 images"
  block_images: 32
  reduction_at_least: 0.30
total_error:                 # 3.3: camera-driven sync, circles of radius about 20 px, 50 images averaged
  radius_px: 20
  images_averaged: 50
  sigma_j_px_about: 0.01     # "repeatability ... with 50 centroids averaged is approximately 0.01 pixels"
  sigma_q_px: 0.033835       # Fig. 2 at radius 20
  predicted_total_px: 0.03528
  measured_mean_std_px: 0.0406407
  step_m: 0.0005
  table1:                    # point: [average horizontal move px, std of moves px]
    1: [0.6424, 0.04933]
    2: [0.6878, 0.01438]
    3: [0.6611, 0.06840]
    4: [0.6379, 0.03635]
    5: [0.6942, 0.03746]
    6: [0.6537, 0.06357]
    7: [0.6290, 0.04081]
    8: [0.6812, 0.02662]
    9: [0.6481, 0.02884]
video_link:                  # 3.2.3 (findings, not fitted here)
  noise_150mV_std_px: {x: 0.05, y: 0.03}
  noise_15mV_std_px: {x: 0.02, y: 0.01}
  amplitude_1p5_to_0p6_change_px_below: 0.004
  cable_0_700ft_change_px_below: 0.007
