# PromptMono parameters: the single source of truth (parsed by pipeline/config/; unknown keys are
# errors). Override with `promptmono <stage> --set key=value` or `dvc exp run -S key=value`.

synth:
  # The embedded synthetic driving world (issue 2). Same seed -> byte-identical raw trees.
  seed: 0
  profile: default          # which entry of `profiles` `dvc repro` renders
  workers: 2                # processes; outputs do not depend on it
  world:                    # street layout (metres); ranges are [low, high] of uniform draws
    road_half_width_m: 6.0  # 3.5 m lane + 2 m parking strip (+ 0.5 m) each side of the centre line
    pavement_width_m: 3.5
    kerb_height_m: 0.14
    curve_amplitude_m: 14.0 # gentle turns: min curve radius ~ 300 m
    curve_wavelength_m: 420.0
    building_width_m: [7.0, 22.0]
    building_depth_m: [8.0, 16.0]
    building_height_m: [6.0, 22.0]
    building_setback_m: [0.3, 5.0]
    building_gap_m: [0.0, 5.0]
    parked_car_probability: 0.55
    lamp_spacing_m: 28.0
    trees_per_lamp_gap: 2
    moving_cars_per_km: 14.0
    moving_speed_mps: [7.0, 13.0]
    oncoming_lane_offset_m: 1.75
    moving_span_m: 300.0
    margin_m: 220.0
  drive:
    speed_mps: [5.0, 15.0]  # urban driving (issue 2)
    speed_period_s: 9.0
    lane_offset_m: -1.75    # right-hand lane centre
    camera_height_m: 1.5
    yaw_wobble_rad: 0.006
    pitch_wobble_rad: 0.003
  profiles:
    tiny:                   # for tests: a few frames of everything, <= 20 s on 2 cores
      render_scale: 0.2
      robotcar:
        chunks: 6
        frames_per_chunk: 3
        lidar_margin_s: 4.5 # covers the +-4 s GT accumulation window
      nuscenes:
        scenes_per_condition: {train: 1, val: 1}
        keyframes_per_scene: 2
        lidar_azimuth_steps: 542
    default:                # the demo: <= 3 min on 2 cores
      render_scale: 0.4
      robotcar:
        chunks: 6
        frames_per_chunk: 30
        lidar_margin_s: 5.0
        stop_s: 0.8         # a short stop in chunk 2 (training) so static-frame filtering has work to do
      nuscenes:
        scenes_per_condition: {train: 2, val: 1}
        keyframes_per_scene: 6
        lidar_azimuth_steps: 1084

extract:
  # Raw dataset trees -> frame manifests (issue 3). Roots default to the synthetic world; point them
  # at the real unpacked datasets (or pass --root) to extract real data.
  robotcar:
    root: data/raw/synthetic/robotcar
    runs:                             # run folder -> condition (the paper's day and night runs)
      2014-12-09-13-21-02: day-clear
      2014-12-16-18-44-24: night
    setting: M                        # M (ADDS 1280x640 -> 512x256) | Mstar (RNW 1152x640 -> 576x320) | paper
    settings:                         # crop [x0, y0, w, h] of the undistorted 1280x960 image -> size [w, h]
      M: {crop: [0, 160, 1280, 640], size: [512, 256]}
      Mstar: {crop: [64, 160, 1152, 640], size: [576, 320]}
      paper: {crop: [64, 144, 1152, 672], size: [576, 320]}   # the paper's text; anisotropic, used by no repo
    train_chunks: [1, 2, 3, 4, 5]
    test_chunks: [6]
    static_threshold_m: 0.1           # ADDS: drop frames moving <= 0.1 m to the next
    motion_source: vo                 # vo | ins: poses for the static filter and T_world_cam
    test_list: {}                     # run -> community test list (RNW/STEPS test_split.txt, or ADDS val_files.txt)
    test_list_format: rnw             # rnw | adds
    adds_mapping: {}                  # run -> ADDS index -> timestamp mapping file (1209_all_files.txt)
    released_gt: {}                   # run -> folder of released GT (ADDS 16-bit PNG /256, STEPS/RNW .npy)
    released_gt_format: npy           # adds_png | npy
    test_stride: 1                    # without a test list: every k-th frame of the test chunks
    gt_window_s: 4.0                  # lms_front accumulation window, +- s (RNW, md4all)
    gt_pose_source: ins               # ins | vo
    workers: 2
  nuscenes:
    root: data/raw/synthetic/nuscenes
    version: v1.0-trainval
    size: [576, 320]                  # md4all network size
    min_speed_mps: 0.5                # md4all depth-training subset: mean ego speed >= this
    lidar_min_dist_m: 1.0             # devkit map_pointcloud_to_image min_dist
    workers: 2
