# The PromptMono pipeline. Every path is written once, here, and passed to the stage as a CLI option.
# Data flows one way: data/raw -> data/interim -> data/translated -> data/pairs -> models -> metrics/reports.
stages:
  synth:
    desc: Render the embedded synthetic world as real RobotCar and nuScenes raw trees (issue 2).
    cmd: python -m stages synth --out data/raw/synthetic --timings metrics/synth_timing.json --preview
    deps:
      - pipeline/synthetic
      - pipeline/geometry
      - pipeline/data/robotcar
      - pipeline/utils
      - pipeline/config.py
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
      - pipeline/data/robotcar
    metrics:
      - metrics/synthetic.json:
          cache: false

plots:
  - data/raw/synthetic/preview.png
