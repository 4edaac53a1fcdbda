# The PromptMono pipeline. Every path is written once, here, and passed to the stage as a CLI option.
# Data flows one way: data/raw -> data/interim -> data/translated -> data/pairs -> models -> metrics/reports.
stages:
  synth:
    desc: Render the embedded synthetic world as real RobotCar and nuScenes raw trees (issue 2).
    cmd: python -m stages synth --out data/raw/synthetic --timings metrics/synth_timing.json --preview
    deps:
      - pipeline/synthetic
      - pipeline/geometry/__init__.py
      - pipeline/geometry/transforms.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/camera.py
      - pipeline/geometry/geodesy.py
      - pipeline/data/robotcar/raw.py
      - pipeline/data/depth_png.py
      - pipeline/data/nuscenes/conditions.py
      - pipeline/data/errors.py
      - pipeline/utils
      - pipeline/config/schema.py
      - pipeline/config/loader.py
      - pipeline/config/synth.py
      - stages/synth.py
    params:
      - synth.seed
      - synth.profile
      - synth.world
      - synth.drive
      - synth.profiles.${synth.profile}
    outs:
      - data/raw/synthetic
    metrics:
      - metrics/synth_timing.json:
          cache: false

  synth_check:
    # The world is re-rendered from the tree's own params (the tree changes with the renderer's code), so
    # data/raw/synthetic stands for the renderer; the realism figures render paired frames (~1 min).
    desc: Figures of the synthetic world against its exact ground truth (warping, reader, devkit) and how hard it is (realism).
    cmd: python -m stages synth-check --root data/raw/synthetic --out metrics/synthetic.json
    deps:
      - data/raw/synthetic
      - pipeline/synthetic/checks.py
      - pipeline/synthetic/nuscenes_check.py
      - pipeline/synthetic/paired.py
      - pipeline/data/stretches.py
      - pipeline/synthetic/realism.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/transforms.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/camera.py
      - pipeline/data/robotcar/raw.py
      - pipeline/data/depth_png.py
      - pipeline/data/depth_prior.py
      - pipeline/data/nuscenes/conditions.py
      - pipeline/data/errors.py
      - pipeline/config/realism.py
      - stages/synth.py
    params:
      - realism.check_frames
      - realism.depth_frames
      - realism.prior_cell_px
      - realism.prior_stretch_m
      - realism.prior_cap_m
    metrics:
      - metrics/synthetic.json:
          cache: false

  synth_paired:
    # The translation score's inputs: the synthetic day TEST frames rendered under every condition of their
    # dataset (same geometry, pose and traffic) and processed exactly as the extraction processes raw frames.
    desc: Paired renders of the synthetic test frames (day / night / rain of the same frames), processed as extracted.
    cmd: python -m stages synth-paired --root data/raw/synthetic --out data/interim/paired
    deps:
      - data/raw/synthetic
      - pipeline/synthetic/paired.py
      - pipeline/synthetic/paired_writer.py
      - pipeline/data/paired_renders.py
      - pipeline/data/robotcar
      - pipeline/data/nuscenes
      - pipeline/data/images.py
      - pipeline/data/depth_png.py
      - pipeline/data/errors.py
      - pipeline/config/realism.py
      - pipeline/config/extract.py
      - stages/synth.py
    params:
      - realism.score_frames
      - extract.robotcar.setting
      - extract.robotcar.settings
      - extract.nuscenes.size
    outs:
      - data/interim/paired

  raw_index_robotcar:
    # A small fingerprint of the raw tree (content of timestamps, poses, camera models, test lists; names and
    # sizes of the image and LiDAR folders): extract_robotcar depends on it, not on the raw root, so DVC never
    # hashes the images (issue 14). Runs on every repro (seconds); unchanged bytes leave the extraction cached.
    # A raw file rewritten in place with the same size is not seen: then `dvc repro --force extract_robotcar`.
    desc: Fingerprint of the RobotCar raw tree the extraction reads (pipeline/data/raw_index.py).
    cmd: python -m stages extract index robotcar --out data/interim/robotcar.index.json
    always_changed: true
    deps:
      - ${extract.robotcar.root}/models
      - pipeline/data/raw_index.py
      - stages/extract.py
    params:
      - extract.robotcar.root
      - extract.robotcar.runs
      - extract.robotcar.test_list
      - extract.robotcar.adds_mapping
      - extract.robotcar.released_gt
      - extract.robotcar.adds_release
    outs:
      - data/interim/robotcar.index.json

  extract_robotcar:
    desc: RobotCar stereo/left -> processed frames, train triplets, test GT from lms_front (issue 3).
    cmd: python -m stages extract robotcar --out data/interim/robotcar --metrics metrics/extract/robotcar.json
    deps:
      - data/interim/robotcar.index.json
      - pipeline/data/robotcar
      - pipeline/data/depth_png.py
      - pipeline/data/images.py
      - pipeline/data/published.py
      - pipeline/data/manifest.py
      - pipeline/data/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/transforms.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/camera.py
      - pipeline/utils
      - pipeline/config/schema.py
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
      - extract.robotcar.adds_unmapped
      - extract.robotcar.adds_release
      - extract.robotcar.released_gt
      - extract.robotcar.released_gt_format
      - extract.robotcar.test_stride
      - extract.robotcar.gt_window_s
      - extract.robotcar.gt_pose_source
      - extract.robotcar.skip_corrupt
    outs:
      - data/interim/robotcar
    metrics:
      - metrics/extract/robotcar.json:
          cache: false

  raw_index_nuscenes:
    # As raw_index_robotcar: the version's tables by content, the CAM_FRONT / LIDAR_TOP / maps folders by names
    # and sizes; extract_nuscenes depends on it instead of the dataroot (~300 GB for v1.0-trainval).
    desc: Fingerprint of the nuScenes dataroot the extraction reads (pipeline/data/raw_index.py).
    cmd: python -m stages extract index nuscenes --out data/interim/nuscenes.index.json
    always_changed: true
    deps:
      - ${extract.nuscenes.root}/${extract.nuscenes.version}
      - pipeline/data/raw_index.py
      - stages/extract.py
    params:
      - extract.nuscenes.root
      - extract.nuscenes.version
    outs:
      - data/interim/nuscenes.index.json

  extract_nuscenes:
    desc: nuScenes CAM_FRONT keyframes + neighbours, md4all subset, val LIDAR_TOP GT (issue 3).
    cmd: python -m stages extract nuscenes --out data/interim/nuscenes --metrics metrics/extract/nuscenes.json
    deps:
      - data/interim/nuscenes.index.json
      - pipeline/data/nuscenes
      - pipeline/data/images.py
      - pipeline/data/published.py
      - pipeline/data/manifest.py
      - pipeline/data/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/transforms.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/camera.py
      - pipeline/utils
      - pipeline/config/schema.py
      - pipeline/config/loader.py
      - pipeline/config/extract.py
      - stages/extract.py
    params:
      - extract.nuscenes.root
      - extract.nuscenes.version
      - extract.nuscenes.size
      - extract.nuscenes.min_speed_mps
      - extract.nuscenes.lidar_min_dist_m
      - extract.nuscenes.skip_corrupt
    outs:
      - data/interim/nuscenes
    metrics:
      - metrics/extract/nuscenes.json:
          cache: false

  gan_train:
    # One CycleGAN per entry of translation.targets (RobotCar: night; nuScenes: night, rain). Depends only
    # on the frames and translation.* params, never on model/loss/train params, so a depth ablation can
    # never retrain it; to keep a trained GAN (real data, another setting), set translation.reuse.<key>.
    foreach: ${translation.targets}
    do:
      desc: CycleGAN day-clear -> ${item.target} on ${item.dataset} (issue 4, paper Eq. 3).
      cmd: python -m stages gan train --dataset ${item.dataset} --target ${item.target} --frames data/interim/${item.dataset} --out models/cyclegan/${key} --metrics metrics/gan/${key}.json
      deps:
        - data/interim/${item.dataset}/frames.parquet
        - data/interim/${item.dataset}/images
        - pipeline/models/cyclegan.py
        - pipeline/models/checkpoint.py
        - pipeline/translation/train.py
        - pipeline/translation/reuse.py
        - pipeline/translation/domains.py
        - pipeline/translation/images.py
        - pipeline/data/images.py
        - pipeline/translation/pool.py
        - pipeline/translation/schedule.py
        - pipeline/translation/stats.py
        - pipeline/data/manifest.py
        - pipeline/data/errors.py
        - pipeline/utils/atomic.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/translation.py
        - stages/gan_train.py
      params:
        - translation.source
        - translation.seed
        - translation.profile
        - translation.profiles
        - translation.reuse.${key}
      outs:
        - models/cyclegan/${key}
      metrics:
        - metrics/gan/${key}.json:
            cache: false

  gan_translate:
    # Every day-clear train frame a sample needs (targets + neighbours), same relative paths as the frames.
    foreach: ${translation.targets}
    do:
      desc: Translate ${item.dataset} day-clear training frames to ${item.target} with G_A (issue 4).
      cmd: python -m stages gan translate --dataset ${item.dataset} --target ${item.target} --checkpoint models/cyclegan/${key}/latest_net_G_A.pth --frames data/interim/${item.dataset} --out data/translated/${item.dataset}/${item.target} --metrics metrics/translate/${key}.json
      deps:
        - models/cyclegan/${key}
        - data/interim/${item.dataset}/frames.parquet
        - data/interim/${item.dataset}/images
        - pipeline/models/cyclegan.py
        - pipeline/models/checkpoint.py
        - pipeline/translation/translate.py
        - pipeline/translation/domains.py
        - pipeline/translation/images.py
        - pipeline/data/images.py
        - pipeline/data/samples.py
        - pipeline/data/manifest.py
        - pipeline/data/errors.py
        - pipeline/utils/atomic.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/translation.py
        - stages/gan_translate.py
      params:
        - translation.source
        - translation.precomputed_dir
        - translation.translate_batch_size
      outs:
        - data/translated/${item.dataset}/${item.target}
      metrics:
        - metrics/translate/${key}.json:
            cache: false

  gan_translate_test:
    # The challenging TEST targets translated back to day with G_B, for Table 1's "Monodepth2 + CycleGAN"
    # (evaluate reads them only with eval.test_time_translation=true). Seconds: a test split's worth of images.
    foreach: ${translation.targets}
    do:
      desc: Translate ${item.dataset} ${item.target} test images back to day with G_B (Table 1, test-time translation).
      cmd: python -m stages gan translate-test --dataset ${item.dataset} --target ${item.target} --checkpoint models/cyclegan/${key}/latest_net_G_B.pth --frames data/interim/${item.dataset} --out data/translated/test-time/${item.dataset}/${item.target} --metrics metrics/translate_test/${key}.json
      deps:
        - models/cyclegan/${key}
        - data/interim/${item.dataset}/frames.parquet
        - data/interim/${item.dataset}/images
        - pipeline/models/cyclegan.py
        - pipeline/models/checkpoint.py
        - pipeline/translation/translate.py
        - pipeline/translation/domains.py
        - pipeline/translation/images.py
        - pipeline/data/images.py
        - pipeline/data/manifest.py
        - pipeline/data/errors.py
        - pipeline/utils/atomic.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/translation.py
        - stages/gan_translate_test.py
      params:
        - translation.source
        - translation.translate_batch_size
      outs:
        - data/translated/test-time/${item.dataset}/${item.target}
      metrics:
        - metrics/translate_test/${key}.json:
            cache: false

  gan_score:
    # The translation score (headline figure of a GAN): translated day test frames against the SAME frames
    # rendered under the target condition (paired renders), beside the identity and a histogram-match
    # baseline; G_B's way back too. Real data has no paired renders: the metrics then give the reason.
    foreach: ${translation.targets}
    do:
      desc: Score the ${item.dataset} ${item.target} GAN on paired renders of the synthetic test frames.
      cmd: python -m stages gan score --dataset ${item.dataset} --target ${item.target} --model models/cyclegan/${key} --paired data/interim/paired/${item.dataset} --frames data/interim/${item.dataset} --metrics metrics/gan_score/${key}.json
      deps:
        - models/cyclegan/${key}
        - data/interim/paired/${item.dataset}
        - data/interim/${item.dataset}/frames.parquet
        - data/interim/${item.dataset}/images
        - pipeline/translation/score.py
        - pipeline/translation/stats.py
        - pipeline/translation/domains.py
        - pipeline/translation/translate.py
        - pipeline/translation/train.py
        - pipeline/translation/pool.py
        - pipeline/translation/schedule.py
        - pipeline/translation/images.py
        - pipeline/data/samples.py
        - pipeline/utils/atomic.py
        - pipeline/utils/hashing.py
        - pipeline/models/cyclegan.py
        - pipeline/models/checkpoint.py
        - pipeline/data/paired_renders.py
        - pipeline/data/images.py
        - pipeline/data/manifest.py
        - pipeline/data/errors.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/translation.py
        - stages/gan_score.py
      params:
        - translation.source
        - translation.translate_batch_size
        - extract.${item.dataset}.root
      metrics:
        - metrics/gan_score/${key}.json:
            cache: false

  pairs:
    foreach: [robotcar, nuscenes]
    do:
      desc: Easy/hard pair manifest of ${item} (day images + their translations) for the depth trainer (issue 4).
      cmd: python -m stages pairs --dataset ${item} --frames data/interim/${item} --translated data/translated/${item} --out data/pairs/${item}.parquet --metrics metrics/pairs/${item}.json
      deps:
        - data/interim/${item}/frames.parquet
        - data/interim/${item}/images
        - data/translated/${item}
        - pipeline/data/pairs.py
        - pipeline/data/samples.py
        - pipeline/data/manifest.py
        - pipeline/data/errors.py
        - pipeline/utils/atomic.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/pairs.py
        - pipeline/config/translation.py
        - stages/pairs.py
      params:
        - pairs.seed
        - pairs.${item}
      outs:
        - data/pairs/${item}.parquet
      metrics:
        - metrics/pairs/${item}.json:
            cache: false

  train:
    foreach: [robotcar, nuscenes]
    do:
      desc: PromptMono training of ${item} (siamese easy/hard pass, L_p + L_sd + smoothness [+ velocity]; issue 5).
      cmd: python -m stages train --dataset ${item} --frames data/interim/${item} --pairs data/pairs/${item}.parquet --out models/promptmono/${item} --checkpoints models/checkpoints/promptmono-${item} --metrics metrics/train/${item}.json
      deps:
        - data/pairs/${item}.parquet
        - data/interim/${item}/frames.parquet
        - data/interim/${item}/images
        - data/translated/${item}
        - pipeline/train
        - pipeline/models/resnet.py
        - pipeline/models/encoder.py
        - pipeline/models/depth_decoder.py
        - pipeline/models/gcpa.py
        - pipeline/models/promptir.py
        - pipeline/models/pose.py
        - pipeline/models/depth_net.py
        - pipeline/models/checkpoint.py
        - pipeline/geometry/warp.py
        - pipeline/geometry/pose_errors.py
        - pipeline/losses
        - pipeline/data/pairs.py
        - pipeline/data/manifest.py
        - pipeline/data/images.py
        - pipeline/utils/atomic.py
        - pipeline/utils/hashing.py
        - pipeline/utils/device.py
        - pipeline/utils/colour.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/model.py
        - pipeline/config/loss.py
        - pipeline/config/train.py
        - stages/train.py
      params:
        - model
        - pose
        - loss
        - train.seed
        - train.profile
        - train.profiles.${train.profile}
        - train.data
        - train.augment
        - train.amp
        - train.cpu_bf16
        - train.deterministic
      outs:
        - models/promptmono/${item}
      # --checkpoints is scratch space, deliberately not an output: DVC neither caches nor deletes it, so a
      # killed run resumes from it; a run uses it only when its fingerprint (params + data) matches
      metrics:
        - metrics/train/${item}.json:
            cache: false

  evaluate:
    foreach: [robotcar, nuscenes]
    do:
      desc: Depth metrics of the trained ${item} model on the test frames (paper Tables 1-2) + flat / mean-depth baselines.
      cmd: python -m stages evaluate --dataset ${item} --frames data/interim/${item} --model models/promptmono/${item}/model.pt --test-time-translations data/translated/test-time/${item} --metrics metrics/${item}.json --report reports/${item}.md --qualitative reports/${item}_qualitative.png --bins-csv reports/${item}_abs_rel_by_distance.csv --per-image reports/${item}_per_image.csv
      deps:
        - models/promptmono/${item}/model.pt
        - data/interim/${item}/frames.parquet
        - data/interim/${item}/images
        - data/interim/${item}/gt
        - data/translated/test-time/${item}
        - pipeline/evaluation/__init__.py
        - pipeline/evaluation/bootstrap.py
        - pipeline/evaluation/clusters.py
        - pipeline/data/stretches.py
        - pipeline/evaluation/evaluate.py
        - pipeline/evaluation/inference.py
        - pipeline/evaluation/metrics.py
        - pipeline/evaluation/paper.py
        - pipeline/evaluation/pose_eval.py
        - pipeline/evaluation/protocols.py
        - pipeline/evaluation/report.py
        - pipeline/evaluation/testset.py
        - pipeline/evaluation/test_time.py
        - pipeline/models/resnet.py
        - pipeline/models/encoder.py
        - pipeline/models/depth_decoder.py
        - pipeline/models/gcpa.py
        - pipeline/models/promptir.py
        - pipeline/models/depth_net.py
        - pipeline/models/pose.py
        - pipeline/models/checkpoint.py
        - pipeline/geometry/warp.py
        - pipeline/geometry/pose_errors.py
        - pipeline/utils/device.py
        - pipeline/data/depth_png.py
        - pipeline/data/depth_prior.py
        - pipeline/data/images.py
        - pipeline/data/manifest.py
        - pipeline/data/robotcar/groundtruth.py
        - pipeline/data/nuscenes/groundtruth.py
        - pipeline/utils/atomic.py
        - pipeline/utils/hashing.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/model.py
        - pipeline/config/evaluation.py
        - stages/evaluate.py
      params:
        - eval.protocols.${item}
        - eval.caps_m.${item}
        - eval.scaling
        - eval.batch_size
        - eval.bins_m
        - eval.qualitative_per_condition
        - eval.mean_depth_baseline
        - eval.prior_cell_px
        - eval.cluster_stretch_m
        - eval.cluster_fallback_frames
        - eval.confidence
        - eval.bootstrap_resamples
        - eval.bootstrap_seed
        - eval.test_time_translation
      outs:
        - reports/${item}.md:
            cache: false
        - reports/${item}_per_image.csv:
            cache: false
      metrics:
        - metrics/${item}.json:
            cache: false
      plots:
        - reports/${item}_abs_rel_by_distance.csv:
            cache: false
            x: bin_centre
            y: abs_rel
            template: scatter
            x_label: GT depth bin centre (m)
            y_label: abs_rel
        - reports/${item}_qualitative.png   # a 1-2 MB figure: cached by DVC, not committed to git

plots:
  - data/raw/synthetic/preview.png
  - models/cyclegan/robotcar-night/dvclive/plots/images
  - models/cyclegan/nuscenes-night/dvclive/plots/images
  - models/cyclegan/nuscenes-rain/dvclive/plots/images
  - models/cyclegan/robotcar-night/dvclive/plots/metrics:
      x: step
  - models/cyclegan/nuscenes-night/dvclive/plots/metrics:
      x: step
  - models/cyclegan/nuscenes-rain/dvclive/plots/metrics:
      x: step
  - models/promptmono/robotcar/dvclive/plots/metrics:
      x: step
  - models/promptmono/nuscenes/dvclive/plots/metrics:
      x: step
  - models/promptmono/robotcar/dvclive/plots/images
  - models/promptmono/nuscenes/dvclive/plots/images
