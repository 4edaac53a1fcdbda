# The PromptMono pipeline. Every path is written once, here, and passed to the stage as a CLI option.
# Data flows one way: data/raw -> data/interim -> data/translated -> data/pairs -> models -> metrics/reports.
stages:
  synth:
    desc: Render the embedded synthetic world as real RobotCar and nuScenes raw trees (issue 2).
    cmd: python -m stages synth --out data/raw/synthetic --timings metrics/synth_timing.json --preview
    deps:
      - pipeline/synthetic
      - pipeline/geometry
      - pipeline/data/robotcar/raw.py
      - pipeline/data/errors.py
      - pipeline/utils
      - pipeline/config/loader.py
      - pipeline/config/synth.py
      - stages/synth.py
    params:
      - synth.seed
      - synth.profile
      - synth.world
      - synth.drive
      - synth.profiles
    outs:
      - data/raw/synthetic
    metrics:
      - metrics/synth_timing.json:
          cache: false

  synth_check:
    desc: Figures of the synthetic world against its exact ground truth (warping, reader, devkit).
    cmd: python -m stages synth-check --root data/raw/synthetic --out metrics/synthetic.json
    deps:
      - data/raw/synthetic
      - pipeline/synthetic/checks.py
      - pipeline/synthetic/nuscenes_check.py
      - pipeline/geometry
      - pipeline/data/robotcar/raw.py
    metrics:
      - metrics/synthetic.json:
          cache: false

  extract_robotcar:
    desc: RobotCar stereo/left -> processed frames, train triplets, test GT from lms_front (issue 3).
    cmd: python -m stages extract robotcar --out data/interim/robotcar
    deps:
      - ${extract.robotcar.root}
      - pipeline/data/robotcar
      - pipeline/data/manifest.py
      - pipeline/data/errors.py
      - pipeline/geometry
      - pipeline/utils
      - pipeline/config/loader.py
      - pipeline/config/extract.py
      - stages/extract.py
    params:
      - extract.robotcar.root
      - extract.robotcar.runs
      - extract.robotcar.setting
      - extract.robotcar.settings
      - extract.robotcar.train_chunks
      - extract.robotcar.test_chunks
      - extract.robotcar.static_threshold_m
      - extract.robotcar.motion_source
      - extract.robotcar.test_list
      - extract.robotcar.test_list_format
      - extract.robotcar.adds_mapping
      - extract.robotcar.released_gt
      - extract.robotcar.released_gt_format
      - extract.robotcar.test_stride
      - extract.robotcar.gt_window_s
      - extract.robotcar.gt_pose_source
    outs:
      - data/interim/robotcar

  extract_nuscenes:
    desc: nuScenes CAM_FRONT keyframes + neighbours, md4all subset, val LIDAR_TOP GT (issue 3).
    cmd: python -m stages extract nuscenes --out data/interim/nuscenes
    deps:
      - ${extract.nuscenes.root}
      - pipeline/data/nuscenes
      - pipeline/data/manifest.py
      - pipeline/data/errors.py
      - pipeline/geometry
      - pipeline/utils
      - pipeline/config/loader.py
      - pipeline/config/extract.py
      - stages/extract.py
    params:
      - extract.nuscenes.root
      - extract.nuscenes.version
      - extract.nuscenes.size
      - extract.nuscenes.min_speed_mps
      - extract.nuscenes.lidar_min_dist_m
    outs:
      - data/interim/nuscenes

plots:
  - data/raw/synthetic/preview.png
