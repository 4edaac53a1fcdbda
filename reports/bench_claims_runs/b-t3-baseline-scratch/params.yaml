synth:
  seed: 0
  profile: bench
  workers: 2
  world:
    street_types:
      residential:
        weight: 0.3
        parking_m: 2.0
        parked_car_probability: 0.65
        pavement_m:
        - 1.8
        - 2.6
        building_setback_m:
        - 2.0
        - 7.0
        building_width_m:
        - 6.0
        - 12.0
        building_height_m:
        - 5.0
        - 10.0
        building_gap_m:
        - 0.0
        - 3.0
        tree_spacing_m:
        - 25.0
        - 60.0
        lamp_sides: 1
      narrow:
        weight: 0.15
        parking_m: 0.0
        pavement_m:
        - 1.4
        - 2.2
        verge: paved
        building_setback_m:
        - 0.0
        - 0.8
        building_width_m:
        - 5.0
        - 14.0
        building_height_m:
        - 7.0
        - 14.0
        building_gap_m:
        - 0.0
        - 1.0
        lamp_sides: 1
      boulevard:
        weight: 0.25
        lanes_per_direction: 2
        parking_m: 2.5
        parked_car_probability: 0.5
        pavement_m:
        - 4.0
        - 6.0
        verge: paved
        building_setback_m:
        - 0.0
        - 2.0
        building_width_m:
        - 12.0
        - 30.0
        building_height_m:
        - 14.0
        - 26.0
        tree_spacing_m:
        - 10.0
        - 16.0
        lamp_spacing_m:
        - 25.0
        - 35.0
      square:
        weight: 0.1
        parking_m: 0.0
        pavement_m:
        - 3.0
        - 5.0
        verge: paved
        open_side: square
        open_depth_m:
        - 25.0
        - 50.0
        building_height_m:
        - 10.0
        - 20.0
      car_park:
        weight: 0.1
        parking_m: 0.0
        parked_car_probability: 0.6
        pavement_m:
        - 2.0
        - 3.0
        open_side: car_park
        open_depth_m:
        - 30.0
        - 60.0
        building_height_m:
        - 5.0
        - 9.0
      park_edge:
        weight: 0.1
        parking_m: 2.0
        parked_car_probability: 0.4
        pavement_m:
        - 2.0
        - 3.0
        open_side: park
        open_depth_m:
        - 40.0
        - 90.0
        tree_spacing_m:
        - 14.0
        - 24.0
    section_length_m:
    - 80.0
    - 250.0
    side_street_half_width_m:
    - 3.5
    - 5.5
    side_street_pavement_m:
    - 1.5
    - 3.0
    side_street_length_m:
    - 50.0
    - 120.0
    cross_junction_probability: 0.4
    turn_probability: 0.6
    turn_angle_deg:
    - 15.0
    - 40.0
    turn_radius_m:
    - 45.0
    - 150.0
    max_heading_deg: 45.0
    max_grade: 0.04
    grade_length_m:
    - 60.0
    - 220.0
    vertical_curve_m: 40.0
    lane_width_m: 3.5
    kerb_height_m: 0.14
    building_width_m:
    - 7.0
    - 22.0
    building_depth_m:
    - 8.0
    - 16.0
    building_height_m:
    - 6.0
    - 22.0
    building_setback_m:
    - 0.3
    - 5.0
    building_gap_m:
    - 0.0
    - 5.0
    lamp_dead_probability: 0.12
    margin_m: 220.0
    traffic:
      oncoming_per_km: 14.0
      outer_lane_per_km: 10.0
      moving_speed_mps:
      - 7.0
      - 13.0
      van_share: 0.15
      bus_share: 0.08
      lead_hold_s:
      - 8.0
      - 30.0
      lead_free_s:
      - 20.0
      - 70.0
      lead_gap_m:
      - 9.0
      - 30.0
      lead_gap_wobble: 0.2
      lead_far_m: 90.0
      lead_closing_mps: 3.5
      pedestrians_per_km: 30.0
      cyclists_per_km: 5.0
  drive:
    speed_mps:
    - 5.0
    - 15.0
    speed_period_s: 9.0
    lane_centre_m: 1.75
    lane_wobble_m: 0.25
    camera_height_m: 1.5
    yaw_wobble_rad: 0.006
    pitch_wobble_rad: 0.003
  profiles:
    tiny:
      render_scale: 0.2
      robotcar:
        chunks: 6
        frames_per_chunk: 3
        lidar_margin_s: 4.5
        test_stretch_gap_m: 0.0
      nuscenes:
        scenes_per_condition:
          train: 1
          val: 1
        keyframes_per_scene: 2
        lidar_azimuth_steps: 542
      render:
        shadowed_lamps: 2
        lamp_reach_m: 80.0
        motion_blur_taps: 4
        glare_downsample: 4
        glossy_downsample: 2
    default:
      render_scale: 0.3
      robotcar:
        chunks: 6
        frames_per_chunk: 20
        lidar_margin_s: 4.5
        stop_s: 0.8
        test_stretches: 5
        test_stretch_gap_m: 100.0
      nuscenes:
        scenes_per_condition:
          train: 2
          val: 1
        keyframes_per_scene: 4
        lidar_azimuth_steps: 1084
      render:
        shadowed_lamps: 3
        lamp_reach_m: 120.0
        motion_blur_taps: 6
        glare_downsample: 4
        glossy_downsample: 2
    bench:
      render_scale: 0.3
      robotcar:
        chunks: 6
        frames_per_chunk: 80
        test_frames: 1700
        test_stretches: 20
        test_stretch_gap_m: 150.0
        lidar_margin_s: 4.5
        stop_s: 0.8
      nuscenes:
        scenes_per_condition:
          train: 24
          val: 12
        keyframes_per_scene: 10
        lidar_azimuth_steps: 1084
      render:
        shadowed_lamps: 4
        lamp_reach_m: 120.0
        motion_blur_taps: 8
        glare_downsample: 4
        glossy_downsample: 2
extract:
  robotcar:
    root: data/raw/synthetic/robotcar
    runs:
      2014-12-09-13-21-02: day-clear
      2014-12-16-18-44-24: night
    setting: M
    settings:
      M:
        crop:
        - 0
        - 160
        - 1280
        - 640
        size:
        - 512
        - 256
      Mstar:
        crop:
        - 64
        - 160
        - 1152
        - 640
        size:
        - 576
        - 320
      paper:
        crop:
        - 64
        - 144
        - 1152
        - 672
        size:
        - 576
        - 320
    train_chunks:
    - 1
    - 2
    - 3
    - 4
    - 5
    test_chunks:
    - 6
    static_threshold_m: 0.1
    motion_source: vo
    test_list: {}
    test_list_format: rnw
    adds_mapping: {}
    adds_unmapped: error
    adds_release: {}
    released_gt: {}
    released_gt_format: npy
    test_stride: 10
    gt_window_s: 4.0
    gt_pose_source: ins
    workers: 2
    skip_corrupt: false
  nuscenes:
    root: data/raw/synthetic/nuscenes
    version: v1.0-trainval
    size:
    - 576
    - 320
    min_speed_mps: 0.5
    lidar_min_dist_m: 1.0
    workers: 2
    skip_corrupt: false
translation:
  source: train
  precomputed_dir: data/external/translated
  reuse:
    robotcar-night: null
    nuscenes-night: null
    nuscenes-rain: null
  seed: 0
  profile: demo
  translate_batch_size: 1
  targets:
    robotcar-night:
      dataset: robotcar
      target: night
    nuscenes-night:
      dataset: nuscenes
      target: night
    nuscenes-rain:
      dataset: nuscenes
      target: rain
  profiles:
    faithful:
      ngf: 64
      n_blocks: 9
      norm: instance
      padding: reflect
      ndf: 64
      n_layers_d: 3
      init_gain: 0.02
      gan_mode: lsgan
      lambda_cycle: 10.0
      lambda_identity: 0.5
      pool_size: 50
      lr: 0.0002
      beta1: 0.5
      beta2: 0.999
      n_epochs: 100
      n_epochs_decay: 100
      iterations_per_epoch: null
      batch_size: 1
      preprocess: resize_and_crop
      load_size: 286
      crop_size: 256
      flip: true
      sample_images: 2
      sample_every: 1
    demo:
      ngf: 16
      n_blocks: 3
      ndf: 16
      lr: 0.0008
      n_epochs: 6
      n_epochs_decay: 6
      iterations_per_epoch: 10
      preprocess: crop
      crop_size: 96
      sample_every: 4
pairs:
  seed: 0
  robotcar:
    hard_views:
      identity: 1.0
      night: 1.0
  nuscenes:
    hard_views:
      identity: 1.0
      night: 1.0
      rain: 1.0
model:
  encoder_layers: 18
  pretrained: null
  monodepth2_weights: null
  init: scratch
  gcpa: false
  prompt: gcpa
  cgpb: true
  num_prompts: 5
  prompt_size:
  - 8
  - 16
  heads: 8
  ffn_expansion: 2.66
  pgm_prompt_dim: 64
  pgm_prompt_len: 5
  pgm_prompt_size:
  - 32
  - 32
  upsample: nearest
  scales:
  - 0
  - 1
  - 2
  - 3
  min_depth: 0.1
  max_depth: 100.0
  init_depth_m: 10.0
pose:
  source: gt
  encoder_layers: 18
  pretrained: null
  output_scale: 0.01
  translation_scale: null
  identity_init: true
loss:
  photometric_weight: 1.0
  sd_weight: 0
  smoothness_weight: 0.001
  velocity_weight: 0.0
  velocity_start_step: 0
  velocity_ramp_steps: 0
  ssim_alpha: 0.85
  automask: true
  min_reprojection: true
  sd_norm: mse
  sd_mean_normalised: false
  sd_teacher: self
  sd_teacher_decay: 0.99
  sd_easy_batchnorm: batch
train:
  seed: 0
  profile: bench
  data: translated
  resume: true
  workers: 0
  amp: true
  cpu_bf16: false
  deterministic: true
  threads: 2
  image_cache_mb: 1024
  augment:
    colour_probability: 0.5
    brightness:
    - 0.8
    - 1.2
    contrast:
    - 0.8
    - 1.2
    saturation:
    - 0.8
    - 1.2
    hue:
    - -0.1
    - 0.1
    flip_probability: 0.5
  profiles:
    paper:
      size:
        robotcar:
        - 512
        - 256
        nuscenes:
        - 576
        - 320
      epochs: 20
      batch_size: 16
      lr: 0.0001
      lr_final: 1.0e-05
      final_epochs: 5
      checkpoint_every: 500
      log_every: 20
      preview_every: 500
    bench:
      size:
        robotcar:
        - 192
        - 96
        nuscenes:
        - 192
        - 96
      epochs: 20
      batch_size: 8
      steps_per_epoch: 30
      lr: 0.0001
      lr_final: 1.0e-05
      final_epochs: 5
      checkpoint_every: 100
      log_every: 10
      preview_every: 200
    demo:
      size:
        robotcar:
        - 192
        - 96
        nuscenes:
        - 192
        - 96
      epochs: 5
      batch_size: 8
      steps_per_epoch: 8
      lr: 0.0001
      lr_final: 1.0e-05
      final_epochs: 1
      checkpoint_every: 20
      log_every: 5
      preview_every: 30
pretrain:
  steps_factor: 4
  seed: 0
eval:
  protocols:
    robotcar: robotcar_adds
    nuscenes: nuscenes_md4all
  caps_m:
    robotcar:
    - 40
    - 60
    nuscenes:
    - 80
  scaling: median
  batch_size: 8
  bins_m:
  - 0
  - 5
  - 10
  - 15
  - 20
  - 25
  - 30
  - 35
  - 40
  - 45
  - 50
  - 55
  - 60
  - 65
  - 70
  - 75
  - 80
  qualitative_per_condition: 2
  mean_depth_baseline: true
  prior_cell_px: 10
  cluster_stretch_m: 100
  cluster_fallback_frames: 10
  confidence: 0.95
  bootstrap_resamples: 2000
  bootstrap_seed: 0
  test_time_translation: false
  translated_day_test: true
realism:
  check_frames: 6
  score_frames: 8
  depth_frames: 200
  prior_cell_px: 10
  prior_stretch_m: 100
  prior_cap_m:
    robotcar: 60
    nuscenes: 80
