# centroid_node parameters (ros2 run vps_centroid centroid_node --ros-args --params-file THIS).
# Every value here is the default; ranges and descriptions: `ros2 param describe /centroid_node NAME`.
# Changeable at run time (`ros2 param set`): all but image_reliability, image_depth, frame_queue,
# image_transport, inline_processing, diagnostics_period_s and opencv_threads. An invalid value is refused with the reason and the old one kept.
/**:
  ros__parameters:
    estimator: weighted          # binary (the paper's method) | weighted | ellipse
    threshold: -1.0              # gray level; < 0: midway between plate and circle levels
    polarity: target             # target (the target file's) | bright | dark | auto
    min_area_px: 12.0            # px^2
    max_area_px: 1000000.0       # px^2
    block_size: 25               # frames per pose_averaged / centroids_averaged (section 3.2.2's M)
    target_file: ""              # target YAML; "" = the packaged 6 x 6 (synthetic_camera's default)
    compensate_tilt: true        # tilt and distortion bias correction (x_corrected, y_corrected, pose)
    sigma_px: 0.0                # per-frame pose covariance noise (px); 0 = from the residuals
    move_threshold_mm: 0.2       # a pose move beyond this restarts the averaging block
    move_threshold_deg: 0.25       # ~10 sigma of single-frame out-of-plane rotation noise
    move_threshold_px: 0.5       # median centroid move that restarts the centroid block
    image_reliability: best_effort   # best_effort (matches every publisher) | reliable
    image_transport: raw         # raw (camera/image_raw) | compressed (camera/image_raw/compressed, jpeg/png)
    image_depth: 1               # KEEP_LAST depth of the image subscription
    frame_queue: 1               # frames the node holds for processing: 1 = only the latest (a replay: its burst)
    inline_processing: true      # frame_queue 1: the input thread processes each frame (false: a worker thread)
    diagnostics_period_s: 1.0
    opencv_threads: 1            # cv2.setNumThreads at start; 0: OpenCV's default (one per core)
    # outputs for people and TF (README topic table)
    overlay_rate_hz: 5.0         # ~/overlay at most this often, drawn only while subscribed; 0: never
    overlay_ids: true            # feature ids on ~/overlay
    axis_length_m: 0.0           # pose axes on ~/overlay; 0: half the target's width
    camera_frame: ""             # optical frame of the pose (REP 103); "": the image's header.frame_id
    target_frame: target         # child frame of target_transform / TF
    publish_tf: true             # also on /tf where tf2_ros is installed
    markers: true                # MarkerArray of the target on 'markers'
    markers_rate_hz: 0.0         # 'markers' at most this often; 0: every frame with a pose
    # bounds (a frame outside them is refused with the reason and counted in /diagnostics)
    max_image_pixels: 5242880    # width x height (5 Mpx, 2560 x 2048)
    frame_budget_s: 1.0          # past it (checked between stages) a frame is abandoned and counted
    max_transitions: 50000       # threshold crossings along the rows: more = noise/texture, refused first
    max_blobs: 5000              # contours: more = refused as too busy
    full_search_every: 30        # every part of the image searched once in this many frames (a strip per frame); tracked in windows between (1: always search in full)
    target_tolerance_m: 0.0      # circle position tolerance of the real target, in the covariances (m)
