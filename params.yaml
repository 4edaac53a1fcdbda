# PromptMono parameters: the single source of truth (parsed by pipeline/config/; unknown keys are
# errors). Override with `promptmono <stage> --set key=value` or `dvc exp run -S key=value`.

synth:
  # The embedded synthetic driving world. Same seed -> byte-identical raw trees.
  seed: 0
  profile: default          # which entry of `profiles` `dvc repro` renders
  workers: 2                # processes; outputs do not depend on it
  world:                    # street layout (metres); ranges are [low, high] of uniform draws
    street_types:           # section types along a route (drawn by weight between junctions)
      residential:          # one lane each way, parking both sides, front gardens, low houses
        weight: 0.3
        parking_m: 2.0
        parked_car_probability: 0.65
        pavement_m: [1.8, 2.6]
        building_setback_m: [2.0, 7.0]
        building_width_m: [6.0, 12.0]
        building_height_m: [5.0, 10.0]
        building_gap_m: [0.0, 3.0]
        tree_spacing_m: [25.0, 60.0]
        lamp_sides: 1
      narrow:               # old-town street: no parking, buildings at the pavement line
        weight: 0.15
        parking_m: 0.0
        pavement_m: [1.4, 2.2]
        verge: paved
        building_setback_m: [0.0, 0.8]
        building_width_m: [5.0, 14.0]
        building_height_m: [7.0, 14.0]
        building_gap_m: [0.0, 1.0]
        lamp_sides: 1
      boulevard:            # two lanes each way, wide pavements, tree rows, tall blocks
        weight: 0.25
        lanes_per_direction: 2
        parking_m: 2.5
        parked_car_probability: 0.5
        pavement_m: [4.0, 6.0]
        verge: paved
        building_setback_m: [0.0, 2.0]
        building_width_m: [12.0, 30.0]
        building_height_m: [14.0, 26.0]
        tree_spacing_m: [10.0, 16.0]
        lamp_spacing_m: [25.0, 35.0]
      square:               # one side an open paved square, buildings behind it
        weight: 0.1
        parking_m: 0.0
        pavement_m: [3.0, 5.0]
        verge: paved
        open_side: square
        open_depth_m: [25.0, 50.0]
        building_height_m: [10.0, 20.0]
      car_park:             # one side a car park (rows of bays), low retail behind
        weight: 0.1
        parking_m: 0.0
        parked_car_probability: 0.6
        pavement_m: [2.0, 3.0]
        open_side: car_park
        open_depth_m: [30.0, 60.0]
        building_height_m: [5.0, 9.0]
      park_edge:            # one side a park (grass and trees, no buildings)
        weight: 0.1
        parking_m: 2.0
        parked_car_probability: 0.4
        pavement_m: [2.0, 3.0]
        open_side: park
        open_depth_m: [40.0, 90.0]
        tree_spacing_m: [14.0, 24.0]
    section_length_m: [80.0, 250.0]  # junctions (side streets) this far apart
    side_street_half_width_m: [3.5, 5.5]
    side_street_pavement_m: [1.5, 3.0]
    side_street_length_m: [50.0, 120.0]
    cross_junction_probability: 0.4  # side streets on both sides (else one)
    turn_probability: 0.6   # a section holds a turn of turn_angle_deg at turn_radius_m
    turn_angle_deg: [15.0, 40.0]
    turn_radius_m: [45.0, 150.0]
    max_heading_deg: 45.0
    max_grade: 0.04         # slopes up to +-4 %
    grade_length_m: [60.0, 220.0]
    vertical_curve_m: 40.0
    lane_width_m: 3.5
    kerb_height_m: 0.14
    building_width_m: [7.0, 22.0]    # building ranges of types that give none
    building_depth_m: [8.0, 16.0]
    building_height_m: [6.0, 22.0]
    building_setback_m: [0.3, 5.0]
    building_gap_m: [0.0, 5.0]
    lamp_dead_probability: 0.12
    margin_m: 220.0         # world built this far beyond the driven route (view distance)
    traffic:                # road users, drawn anew for every traversal (per km of road)
      oncoming_per_km: 14.0
      outer_lane_per_km: 10.0
      moving_speed_mps: [7.0, 13.0]
      van_share: 0.15
      bus_share: 0.08
      lead_hold_s: [8.0, 30.0]  # the vehicle ahead keeps pace this long...
      lead_free_s: [20.0, 70.0] # ...then none for this long
      lead_gap_m: [9.0, 30.0]
      lead_gap_wobble: 0.2
      lead_far_m: 90.0
      lead_closing_mps: 3.5
      pedestrians_per_km: 30.0
      cyclists_per_km: 5.0
  drive:
    speed_mps: [5.0, 15.0]  # urban driving
    speed_period_s: 9.0
    lane_centre_m: 1.75     # inner lane centre, on the dataset's side (RobotCar/Singapore left, Boston right)
    lane_wobble_m: 0.25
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
        test_stretch_gap_m: 0.0   # the test frames right after the training frames (one laser window)
      nuscenes:
        scenes_per_condition: {train: 1, val: 1}
        keyframes_per_scene: 2
        lidar_azimuth_steps: 542
      render:               # renderer quality knobs (every effect is on; these are cheaper settings)
        shadowed_lamps: 2   # per surface point, its 2 nearest lamps cast shadow rays
        lamp_reach_m: 80.0
        motion_blur_taps: 4
        glare_downsample: 4
        glossy_downsample: 2
    default:                # the demo (make demo): 2-3 min on 2 cores
      render_scale: 0.3     # 384x288 rays for a 1280x960 frame (training runs at 192x96)
      robotcar:
        chunks: 6
        frames_per_chunk: 20
        lidar_margin_s: 4.5 # covers the +-4 s GT accumulation window
        stop_s: 0.8         # a short stop in chunk 2 (training) so static-frame filtering has work to do
        test_stretches: 5   # the 20 test frames: 5 stretches of 4, >= 100 m of street apart
        test_stretch_gap_m: 100.0
      nuscenes:
        scenes_per_condition: {train: 2, val: 1}
        keyframes_per_scene: 4
        lidar_azimuth_steps: 1084
      render:
        shadowed_lamps: 3   # K nearest lamps of each point with shadow rays (farther ones unshadowed)
        lamp_reach_m: 120.0 # lamps (and lit vehicles) farther from the camera are ignored
        motion_blur_taps: 6 # at most this many samples along the flow over the exposure
        glare_downsample: 4 # wide glare halos at 1/4 of the render resolution
        glossy_downsample: 2
    bench:                  # the claims benchmark (reports/bench_claims.md)
      render_scale: 0.3     # Use with extract.robotcar.test_stride=10: 170 test frames per condition
      robotcar:
        chunks: 6
        frames_per_chunk: 80      # 400 training frames per run (5 chunks)
        test_frames: 1700         # chunk 6: 20 stretches of 85 frames (~5 s, ~50 m of street each)...
        test_stretches: 20
        test_stretch_gap_m: 150.0 # ...at least 150 m of street apart (independent samples)
        lidar_margin_s: 4.5
        stop_s: 0.8
      nuscenes:
        scenes_per_condition: {train: 24, val: 12} # 12 val streets x 3 conditions (120 keyframes per condition);
                                                   # 24 train scenes: 216 md4all (day-clear) training samples
        keyframes_per_scene: 10
        lidar_azimuth_steps: 1084
      render:
        shadowed_lamps: 4
        lamp_reach_m: 120.0
        motion_blur_taps: 8
        glare_downsample: 4
        glossy_downsample: 2

extract:
  # Raw dataset trees -> frame manifests. Roots default to the synthetic world; point them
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
    adds_unmapped: error              # list names the mapping lacks: error (count + prefixes) | skip (score the rest)
    adds_release: {}                  # run -> ADDS released test folder (day_val_451; GT in day_val_451_gt):
                                      # its images and GT are the run's test set (setting M; docs/real_data.md)
    released_gt: {}                   # run -> folder of released GT (ADDS 16-bit PNG /256, STEPS/RNW .npy)
    released_gt_format: npy           # adds_png | npy
    test_stride: 1                    # without a test list: every k-th frame of the test chunks
    gt_window_s: 4.0                  # lms_front accumulation window, +- s (RNW, md4all)
    gt_pose_source: ins               # ins | vo
    workers: 2
    skip_corrupt: false               # true: drop frames whose PNG is missing/corrupt (listed in summary.json)
  nuscenes:
    root: data/raw/synthetic/nuscenes
    version: v1.0-trainval
    size: [576, 320]                  # md4all network size
    min_speed_mps: 0.5                # md4all depth-training subset: mean ego speed >= this
    lidar_min_dist_m: 1.0             # devkit map_pointcloud_to_image min_dist
    workers: 2
    skip_corrupt: false               # true: drop frames whose blobs are missing/corrupt (listed in summary.json)

translation:
  # CycleGAN day-clear -> night / rain (paper §3.2.1, Eq. 4). Defaults of every profile are the
  # original CycleGAN's (docs/reference/model.md §4: junyanz/pytorch-CycleGAN-and-pix2pix options and networks.py).
  source: train                       # train: train a GAN per target | precomputed: copy images from precomputed_dir
  precomputed_dir: data/external/translated   # <dir>/<dataset>/<target>/<manifest image path> (source=precomputed)
  reuse:                              # key -> a trained GAN folder (a copy of models/cyclegan/<key>) that gan_train@key
                                      # copies instead of training (a crop change keeps the GAN; docs/real_data.md);
                                      # null = train. One param per key, so setting one reruns only that GAN.
    robotcar-night: null
    nuscenes-night: null
    nuscenes-rain: null
  seed: 0                             # torch init; data order, crops, flips and pool draws per (seed, epoch)
  profile: demo                       # which entry of `profiles` is trained; use faithful on real data
  translate_batch_size: 1             # images per generator call (can move rare pixels by 1/255); 1 is fastest on
                                      # CPU (demo G at 512x256: 14.8 img/s vs 11.3 at 4); use 8-16 on a GPU
  targets:                            # the GANs (dvc.yaml foreach): RobotCar has no rain (paper §4.1, md4all)
    robotcar-night: {dataset: robotcar, target: night}   # day run 2014-12-09 -> night run 2014-12-16
    nuscenes-night: {dataset: nuscenes, target: night}   # day-clear scenes -> night scenes
    nuscenes-rain: {dataset: nuscenes, target: rain}     # day-clear scenes -> day-rain scenes
  profiles:                           # named GAN configurations (fields default to the faithful values)
    faithful:                         # the published CycleGAN (cycle_gan_model.py, train_options.py)
      ngf: 64                         # generator base width (resnet_9blocks)
      n_blocks: 9                     # residual blocks: 11,378,179 generator parameters
      norm: instance                  # InstanceNorm2d(affine=False, no running stats); the only one supported
      padding: reflect                # reflection padding in the residual blocks and the 7x7 convs
      ndf: 64                         # discriminator base width (70x70 PatchGAN: 2,764,737 parameters)
      n_layers_d: 3                   # PatchGAN conv layers (basic = 3 -> 70x70 receptive field)
      init_gain: 0.02                 # init_type normal: weights ~ N(0, 0.02), biases 0
      gan_mode: lsgan                 # lsgan (MSE to 1/0) | vanilla (BCE)
      lambda_cycle: 10.0              # lambda_A = lambda_B: weight of the L1 cycle losses
      lambda_identity: 0.5            # identity L1 weight, times lambda_cycle (an effective 5)
      pool_size: 50                   # image pool of generated images shown to the discriminators
      lr: 0.0002                      # Adam initial learning rate
      beta1: 0.5                      # Adam beta1
      beta2: 0.999                    # Adam beta2
      n_epochs: 100                   # epochs at the initial LR
      n_epochs_decay: 100             # then epochs of linear decay towards 0 (lr policy linear)
      iterations_per_epoch: null      # null: the original epoch of max(|A|, |B|) / batch_size iterations
      batch_size: 1                   # images per domain per iteration
      preprocess: resize_and_crop     # resize_and_crop | scale_width_and_crop | crop (no resize)
      load_size: 286                  # resize target (square for resize_and_crop, width for scale_width_and_crop)
      crop_size: 256                  # random training crop (square; a multiple of 4)
      flip: true                      # random horizontal flips
      sample_images: 2                # held-out day images in the sample grid (dvclive)
      sample_every: 1                 # epochs between sample grids (and the last epoch)
    demo:                             # the embedded demo (make demo): 40-50 s per GAN on 2 CPU cores
      ngf: 16                         # 1/4 width ...
      n_blocks: 3                     # ... and 3 blocks: 272,515 generator parameters instead of 11.4 M
      ndf: 16                         # 1/4 width PatchGAN: 175,089 parameters instead of 2,764,737
      lr: 0.0008                      # 4x the faithful LR: only 120 iterations (rain learns little at 2e-4)
      n_epochs: 6                     # 6 epochs at lr, then ...
      n_epochs_decay: 6               # ... 6 decaying: 12 short epochs ...
      iterations_per_epoch: 10        # ... of 10 iterations = 120 crops per domain (faithful: 200 x max(|A|, |B|))
      preprocess: crop                # full-resolution crops: train at the scale we translate at
      crop_size: 96                   # 1/7 of the faithful crop's pixels
      sample_every: 4                 # 3 sample grids instead of 12 (0.5 s each)

pairs:
  # Easy/hard pair manifests (paper §3.2.1): each sample's hard view is drawn from these views
  # (relative weights, normalised) so conditions are uniformly distributed in a minibatch (paper §4.2).
  seed: 0                             # seed of the per-minibatch hard-view draw (recorded in the manifest)
  robotcar:                           # views: identity | night | rain (a translation must exist for each)
    hard_views: {identity: 1.0, night: 1.0}              # RobotCar: day or day->night, half each
  nuscenes:                           # relative weights; 0 drops a view
    hard_views: {identity: 1.0, night: 1.0, rain: 1.0}   # nuScenes: day, day->night, day->rain, a third each

model:
  # The depth network (paper §3.3). Table 3/4 ablations: gcpa false (baseline decoder),
  # cgpb false (GCPA without CGPB), prompt pgm_pim (PromptIR's PGM+PIM at the same place).
  encoder_layers: 18                  # 18 | 50 (paper Tables 1-2 backbones)
  pretrained: null                    # torchvision ImageNet file (resnet18-f37072fd.pth); null = random init (no
                                      # download here: the demo trains from scratch)
  monodepth2_weights: null            # a Monodepth2 weights folder (encoder.pth, depth.pth[, pose*.pth]) to start from
  init: scratch                       # scratch: the encoder starts from `pretrained` (null: random) | pretrained:
                                      # from the dataset's shared encoder (stage pretrain, section `pretrain`)
  gcpa: true                          # one prompt module at the deepest decoder level (Eq. 15)
  prompt: gcpa                        # gcpa | pgm_pim
  cgpb: true                          # content-gated perception block (Eq. 11)
  num_prompts: 5                      # N (docs/reference/model.md §5: 1.10 M parameters at C=256 for N=5)
  prompt_size: [8, 16]                # stored prompt H, W (1/32 of 256x512), resized to any feature size
  heads: 8                            # k of Eq. 12
  ffn_expansion: 2.66                 # GDFN width (Restormer)
  pgm_prompt_dim: 64                  # PGM+PIM: 64-ch prompts, 5 of them, 32x32 -> 1.70 M (the paper's 1.7M)
  pgm_prompt_len: 5
  pgm_prompt_size: [32, 32]
  upsample: nearest                   # Monodepth2's decoder (the paper's Eq. 15 prose says bilinear)
  scales: [0, 1, 2, 3]
  min_depth: 0.1
  max_depth: 100.0
  init_depth_m: 10.0                  # disparity-head bias: the untrained net predicts ~10 m (null: Monodepth2 init)

pose:
  source: gt                          # learned (the paper: Monodepth2 pose net) | gt (the dataset's VO/INS/ego
                                      # poses). The CPU demo uses gt: in its 60 steps a learned pose net (even
                                      # with velocity supervision) leaves depth at the flat baseline
  encoder_layers: 18
  pretrained: null
  output_scale: 0.01                  # Monodepth2 (rotation; translation too unless translation_scale is set)
  translation_scale: null             # null = output_scale; ~1 suits metric (velocity-supervised) translation
  identity_init: true                 # last pose conv x1e-3: the untrained net predicts ~no motion

loss:
  photometric_weight: 1.0             # lambda_p (Eq. 14)
  sd_weight: 4.0                      # lambda_sd; 0 = no self-distillation (Table 3)
  smoothness_weight: 0.001            # lambda_smooth (/ 2^s per scale)
  velocity_weight: 0.0                # weak velocity supervision (the paper's "v" rows); 0 = off
  velocity_start_step: 0              # the velocity term joins the loss at this step (from scratch, a term on at
                                      # step 0 fixes |t| before the direction forms: bench_selfsup.md uses 150)
  velocity_ramp_steps: 0              # weight 0 -> velocity_weight linearly over this many steps from the start
  ssim_alpha: 0.85
  automask: true
  min_reprojection: true
  sd_norm: mse                        # Eq. 9 as the per-pixel mean squared error (mse | l1)
  sd_mean_normalised: false           # true: each branch's 1/D over its own image mean first (a scale-free L_sd;
                                      # alone it does not stop the learned-pose collapse: bench_selfsup.md R8)
  sd_teacher: self                    # easy-branch net: self (the paper: the depth net, no grad) | ema (mean
  sd_teacher_decay: 0.99              # teacher: a moving average of it; stable with learned poses)
  sd_easy_batchnorm: batch            # BatchNorm in the easy pass: batch (its own batch statistics, running statistics
                                      # untouched) | update (a plain train-mode pass: running statistics drift to day)

train:
  seed: 0
  profile: demo                       # paper | bench | demo (the embedded default must fit make demo's budget)
  data: translated                    # translated (day + translations, the paper) | day | night (Table 1 rows)
  resume: true                        # continue from the checkpoint folder's last.pt when it belongs to this run
  workers: 0                          # data-loading processes (0 = main process); results do not depend on it
  amp: true                           # CUDA: bf16 autocast + channels_last
  cpu_bf16: false
  deterministic: true
  threads: auto                       # CPU threads: auto = the cores other processes leave free (re-checked every
                                      # 30 s: a busy process beside the run takes one) | a count | null (one per core).
                                      # Float rounding depends on the count: runs with equal counts are bit-identical
  image_cache_mb: 1024                # decoded images kept in memory per data process (0 = off); results unchanged
  augment:                            # Monodepth2 (same draw for all frames of a sample)
    colour_probability: 0.5
    brightness: [0.8, 1.2]
    contrast: [0.8, 1.2]
    saturation: [0.8, 1.2]
    hue: [-0.1, 0.1]
    flip_probability: 0.5
  profiles:
    paper:                            # paper §4.2: 20 epochs, batch 16, 1e-4 -> 1e-5 for the last 5 epochs
      size: {robotcar: [512, 256], nuscenes: [576, 320]}
      epochs: 20
      batch_size: 16
      lr: 0.0001
      lr_final: 0.00001
      final_epochs: 5
      checkpoint_every: 500
      log_every: 20
      preview_every: 500
    bench:                            # longer synthetic runs for the comparison table (README): 600 steps,
      size: {robotcar: [192, 96], nuscenes: [192, 96]}   # ~10 min per model on 2 CPU cores
      epochs: 20
      batch_size: 8
      steps_per_epoch: 30
      lr: 0.0001
      lr_final: 0.00001
      final_epochs: 5
      checkpoint_every: 100
      log_every: 10
      preview_every: 200
    demo:                             # make demo: 40 steps, 50-70 s per dataset on 2 CPU cores
      size: {robotcar: [192, 96], nuscenes: [192, 96]}
      epochs: 5
      batch_size: 8
      steps_per_epoch: 8
      lr: 0.0001
      lr_final: 0.00001
      final_epochs: 1
      checkpoint_every: 20
      log_every: 5
      preview_every: 30

pretrain:
  # The shared in-domain encoder, a stand-in for ImageNet weights (docs/pretraining.md). With model.init: pretrained
  # every training row of a dataset starts its encoder from one Monodepth2 run (baseline decoder, no L_sd, day-clear
  # images only; the rows' pose.source, losses and size; it starts from model.pretrained) and a fresh decoder.
  # Off by default: on the demo profile it would add 4x the demo's training time to make demo.
  steps_factor: 4                     # its budget: this many times a row's train.profiles.<profile> (epochs x 4)
  seed: 0                             # its init and data order (not train.seed: a row's seeds share one encoder)

eval:
  # Depth evaluation on the extracted test frames (paper Tables 1-2; pipeline/evaluation/protocols.py
  # documents each protocol and its source). Metrics: metrics/<dataset>.json as night.60m.abs_rel etc.
  protocols:                          # dataset -> order of masking / median scaling / clamping / capping
    robotcar: robotcar_adds           # ADDS: ratio over all GT > 0, clamp [1e-3, 80], then gt <= cap (Table 1 M rows)
                                      # robotcar_rnw: RNW/STEPS (cap before scaling; needs setting Mstar; Table 1 M* rows)
    nuscenes: nuscenes_md4all         # md4all: 0.1 < gt < cap, clamp [0.1, cap] (Table 2)
  caps_m:                             # "Max depth" columns (whole metres: they name the metrics, 40m / 60m / 80m)
    robotcar: [40, 60]
    nuscenes: [80]
  scaling: median                     # median: per-image median ratio | none: metric models (velocity / GT poses)
  batch_size: 8                       # images per forward pass (results do not depend on it)
  bins_m: [0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60, 65, 70, 75, 80]   # abs_rel-by-distance bin edges
  qualitative_per_condition: 2        # input | prediction | GT rows per condition in the figure
  mean_depth_baseline: true           # also score the mean GT depth of the other clusters' test images (and always flat)
  prior_cell_px: 10                   # ... averaged over square cells of this many GT pixels (pipeline/data/depth_prior.py)
  cluster_stretch_m: 100              # test-set clusters: RobotCar stretches of this travelled distance; nuScenes scenes
  cluster_fallback_frames: 10         # RobotCar frames without a pose: stretches of this many consecutive frames
  confidence: 0.95                    # percentile-bootstrap interval of every mean metric (metrics: <cond>.ci.<cap>)
  bootstrap_resamples: 2000           # resamples of the test images per condition and cap
  bootstrap_seed: 0                   # with the condition and cap: reruns give the same intervals
  test_time_translation: false        # true: night / rain test images translated back to day first (stage
                                      # gan_translate_test, G_B): Table 1's Monodepth2 + CycleGAN with train.data=day
  translated_day_test: false          # true: also score the day test frames translated to night / rain by the
                                      # GAN's G_A (stage gan_translate_day_test) against their own day GT, as
                                      # night_translated / day-rain_translated beside the rendered conditions
                                      # (the transfer gap, docs/evaluation.md); false: that stage only writes a
                                      # record. Off by default: it costs about one gan_translate_test per GAN

realism:
  # How hard the synthetic world is, from paired renders (one frame rendered under several conditions;
  # synthetic world only). Figures: metrics/synthetic.json "realism" (pipeline/synthetic/realism.py) and the
  # translation score metrics/gan_score/<key>.json (pipeline/translation/score.py).
  check_frames: 6                     # frames per dataset rendered day / night (2 noise seeds) / rain, and their
                                      # renderer decomposition, for synth_check (~1 min on the default profile)
  score_frames: 8                     # day TEST frames per dataset rendered under every target condition (gan_score)
  depth_frames: 200                   # GT depth maps per dataset (evenly spaced) for the depth-spread and prior figures
  prior_cell_px: 10                   # mean-depth prior: square cells of this many GT pixels (pipeline/data/depth_prior.py)
  prior_stretch_m: 100                # RobotCar prior clusters: stretches of this travelled distance (nuScenes: scenes)
  prior_cap_m: {robotcar: 60, nuscenes: 80}   # GT scored up to this depth (metres)
