# synthetic_camera parameters (ros2 run vps_centroid synthetic_camera --ros-args --params-file THIS).
# Every value here is the default; with them synthetic_camera and centroid_node work together.
/**:
  ros__parameters:
    preset: ideal                # ideal | camera_sync | board_sync | external_sync | vcr (paper Fig. 4)
    effects: [""]                # extra/changed effects, "NAME:param=value,..."; "NAME:off" removes one
    seed: 0
    target_file: ""              # "" = the packaged 6 x 6 (centroid_node's default)
    width: 640
    height: 480
    radius_px: 15.0              # circle radius front-on at distance_m (sets the focal length)
    distance_m: 0.5
    tilt_deg: 0.0
    tilt_axis: "y"
    blur_px: 0.0                 # optical blur, Gaussian PSF sigma (px); 0 = sharp
    offset_px: [0.0, 0.0]        # sub-pixel placement of the target (px)
    stage_step_mm: 0.0           # > 0: a translation stage along camera x (section 3.3)
    frames_per_step: 50
    stage_steps: 10
    fps: 15.0                    # the paper's 15 images/s
    max_rate: false              # publish as fast as possible (benchmarks)
    pool_frames: 0               # with max_rate: cycle this many pre-rendered frames
    frames: 0                    # stop after this many frames (0: endless)
    encoding: mono8              # mono8 | mono16
    frame_id: camera
    reliability: reliable        # publishers' QoS (reliable matches every subscriber)
    depth: 2
    # a simulated robot carrying the camera (README: "The robot")
    robot_program: ""            # '' (off) | verification | calibration
    robot_frames_per_station: 30
    robot_joint_offset_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
