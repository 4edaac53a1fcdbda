# The PromptMono pipeline. Every path is written once, here, and passed to the stage as a CLI option.
# Data flows one way: data/raw -> data/interim -> data/translated -> data/pairs -> models -> metrics/reports.
stages:
  synth:
    desc: Render the embedded synthetic world as real RobotCar and nuScenes raw trees.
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
    # hashes the images. Runs on every repro (seconds); unchanged bytes leave the extraction cached.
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
    desc: RobotCar stereo/left -> processed frames, train triplets, test GT from lms_front.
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
    desc: nuScenes CAM_FRONT keyframes + neighbours, md4all subset, val LIDAR_TOP GT.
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
      desc: CycleGAN day-clear -> ${item.target} on ${item.dataset} (paper Eq. 4).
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
      desc: Translate ${item.dataset} day-clear training frames to ${item.target} with G_A.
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

  gan_translate_day_test:
    # The day-clear TEST targets translated to night / rain with G_A (the generator of the training translations),
    # same relative paths as the frames; evaluate scores them against the day GT as night_translated /
    # day-rain_translated beside the rendered conditions (the transfer gap), only with eval.translated_day_test=true.
    # With it false (the default) the stage writes only the record that nothing was translated (seconds).
    foreach: ${translation.targets}
    do:
      desc: Translate ${item.dataset} day test images to ${item.target} with G_A (scored against the day GT; the transfer gap).
      cmd: python -m stages gan translate-day-test --dataset ${item.dataset} --target ${item.target} --checkpoint models/cyclegan/${key}/latest_net_G_A.pth --frames data/interim/${item.dataset} --out data/translated/day-test/${item.dataset}/${item.target} --metrics metrics/translate_day_test/${key}.json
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
        - pipeline/utils/hashing.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/translation.py
        - pipeline/config/evaluation.py
        - stages/gan_translate_day_test.py
      params:
        - translation.source
        - translation.translate_batch_size
        - eval.translated_day_test
      outs:
        - data/translated/day-test/${item.dataset}/${item.target}
      metrics:
        - metrics/translate_day_test/${key}.json:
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
      desc: Easy/hard pair manifest of ${item} (day images + their translations) for the depth trainer.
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

  pretrain:
    # The shared encoder a training row starts from with model.init: pretrained, instead of ImageNet weights
    # (docs/pretraining.md): Monodepth2 on the day-clear samples alone (baseline decoder, no L_sd, the rows' pose
    # source), pretrain.steps_factor x a row's budget. It reads the frames, not the pairs: no translation is needed.
    # Its params are the rows' minus the Table 3/4 switches (gcpa, prompt, cgpb, sd_*, train.data, train.seed), so
    # every row of a dataset shares it. With model.init: scratch (the default) it writes only a record (seconds).
    foreach: [robotcar, nuscenes]
    do:
      desc: Pretrain the ${item} depth encoder (Monodepth2, day images only) that model.init=pretrained rows start from.
      cmd: python -m stages pretrain --dataset ${item} --frames data/interim/${item} --out models/pretrained/${item} --checkpoints models/checkpoints/pretrain-${item} --metrics metrics/pretrain/${item}.json
      deps:
        - data/interim/${item}/frames.parquet
        - data/interim/${item}/images
        - pipeline/train
        - pipeline/models/resnet.py
        - pipeline/models/encoder.py
        - pipeline/models/depth_decoder.py
        - pipeline/models/pose.py
        - pipeline/models/depth_net.py
        - pipeline/models/checkpoint.py
        - pipeline/geometry/warp.py
        - pipeline/geometry/pose_errors.py
        - pipeline/losses
        - pipeline/data/pairs.py
        - pipeline/data/samples.py
        - pipeline/data/manifest.py
        - pipeline/data/images.py
        - pipeline/data/errors.py
        - pipeline/utils/atomic.py
        - pipeline/utils/hashing.py
        - pipeline/utils/device.py
        - pipeline/utils/colour.py
        - pipeline/config/schema.py
        - pipeline/config/loader.py
        - pipeline/config/model.py
        - pipeline/config/loss.py
        - pipeline/config/train.py
        - pipeline/config/pairs.py
        - pipeline/config/pretrain.py
        - stages/pretrain.py
      params:
        - model.init
        - model.encoder_layers
        - model.pretrained
        - model.upsample
        - model.scales
        - model.min_depth
        - model.max_depth
        - model.init_depth_m
        - pose
        - loss.photometric_weight
        - loss.smoothness_weight
        - loss.velocity_weight
        - loss.velocity_start_step
        - loss.velocity_ramp_steps
        - loss.ssim_alpha
        - loss.automask
        - loss.min_reprojection
        - train.profile
        - train.profiles.${train.profile}
        - train.augment
        - train.amp
        - train.cpu_bf16
        - train.deterministic
        - pretrain
      outs:
        - models/pretrained/${item}
      # --checkpoints is scratch space as in train: a killed pretraining run resumes from it
      metrics:
        - metrics/pretrain/${item}.json:
            cache: false

  train:
    foreach: [robotcar, nuscenes]
    do:
      desc: PromptMono training of ${item} (siamese easy/hard pass, L_p + L_sd + smoothness [+ velocity]).
      cmd: python -m stages train --dataset ${item} --frames data/interim/${item} --pairs data/pairs/${item}.parquet --init models/pretrained/${item} --out models/promptmono/${item} --checkpoints models/checkpoints/promptmono-${item} --metrics metrics/train/${item}.json
      deps:
        - data/pairs/${item}.parquet
        - models/pretrained/${item}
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
      cmd: python -m stages evaluate --dataset ${item} --frames data/interim/${item} --model models/promptmono/${item}/model.pt --test-time-translations data/translated/test-time/${item} --translated-day-test data/translated/day-test/${item} --metrics metrics/${item}.json --report reports/${item}.md --qualitative reports/${item}_qualitative.png --bins-csv reports/${item}_abs_rel_by_distance.csv --per-image reports/${item}_per_image.csv
      deps:
        - models/promptmono/${item}/model.pt
        - data/interim/${item}/frames.parquet
        - data/interim/${item}/images
        - data/interim/${item}/gt
        - data/translated/test-time/${item}
        - data/translated/day-test/${item}   # read only with eval.translated_day_test=true (the transfer gap)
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
        - pipeline/evaluation/translated.py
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
        - eval.translated_day_test
      outs:
        - reports/${item}.md:
            cache: false
        - reports/${item}_per_image.csv:
            cache: false
        - reports/${item}_abs_rel_by_distance.csv:   # drawn by the top-level plot eval/by_distance
            cache: false
      metrics:
        - metrics/${item}.json:
            cache: false
      plots:
        - reports/${item}_qualitative.png   # a 1-2 MB figure: cached by DVC, not committed to git

# `dvc plots show` / `dvc plots diff` (docs/plots.md): grouped charts in the page plots/page.html, which carries
# Vega inline and renders offline (.dvc/config plots.html_template). Templates (.dvc/plots/): runs = the series of
# a plot overlaid, one panel per run; runs_grid = one row per series; by_condition / by_distance = evaluation CSVs.
plots:
  # Depth training (dvclive of the train stages): the loss terms by scale, then the diagnostics
  - train/total:
      title: Depth training - total loss L (Eq. 14, mean over the scales)
      template: runs
      x: step
      x_label: training step
      y_label: L
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/loss/total.tsv: total
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/total.tsv: total
  - train/photometric:
      title: Photometric loss L_p by scale (0 = full resolution)
      template: runs
      x: step
      x_label: training step
      y_label: L_p
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/loss/photometric/0.tsv: '0'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/photometric/1.tsv: '1'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/photometric/2.tsv: '2'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/photometric/3.tsv: '3'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/photometric/0.tsv: '0'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/photometric/1.tsv: '1'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/photometric/2.tsv: '2'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/photometric/3.tsv: '3'
  - train/distillation:
      title: Self-distillation loss L_sd by scale (translated samples; before its weight)
      template: runs
      x: step
      x_label: training step
      y_label: L_sd
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/loss/distillation/0.tsv: '0'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/distillation/1.tsv: '1'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/distillation/2.tsv: '2'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/distillation/3.tsv: '3'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/distillation/0.tsv: '0'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/distillation/1.tsv: '1'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/distillation/2.tsv: '2'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/distillation/3.tsv: '3'
  - train/smoothness:
      title: Edge-aware smoothness by scale (before its weight lambda / 2^s)
      template: runs
      x: step
      x_label: training step
      y_label: smoothness
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/loss/smoothness/0.tsv: '0'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/smoothness/1.tsv: '1'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/smoothness/2.tsv: '2'
        models/promptmono/robotcar/dvclive/plots/metrics/loss/smoothness/3.tsv: '3'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/smoothness/0.tsv: '0'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/smoothness/1.tsv: '1'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/smoothness/2.tsv: '2'
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/smoothness/3.tsv: '3'
  - train/velocity:
      title: Weak velocity supervision (learned pose with loss.velocity_weight > 0)
      template: runs
      x: step
      x_label: training step
      y_label: metres
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/loss/velocity.tsv: velocity
        models/promptmono/robotcar/dvclive/plots/metrics/loss/translation_m.tsv: translation_m
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/velocity.tsv: velocity
        models/promptmono/nuscenes/dvclive/plots/metrics/loss/translation_m.tsv: translation_m
  - train/pose:
      title: Learned pose against the dataset poses (pose.source learned)
      template: runs_grid
      x: step
      x_label: training step
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/pose/rotation_error_deg.tsv: rotation_error_deg
        models/promptmono/robotcar/dvclive/plots/metrics/pose/translation_error_m.tsv: translation_error_m
        models/promptmono/robotcar/dvclive/plots/metrics/pose/translation_error_pct.tsv: translation_error_pct
        models/promptmono/robotcar/dvclive/plots/metrics/pose/translation_ratio.tsv: translation_ratio
        models/promptmono/robotcar/dvclive/plots/metrics/pose/translation_cosine.tsv: translation_cosine
        models/promptmono/nuscenes/dvclive/plots/metrics/pose/rotation_error_deg.tsv: rotation_error_deg
        models/promptmono/nuscenes/dvclive/plots/metrics/pose/translation_error_m.tsv: translation_error_m
        models/promptmono/nuscenes/dvclive/plots/metrics/pose/translation_error_pct.tsv: translation_error_pct
        models/promptmono/nuscenes/dvclive/plots/metrics/pose/translation_ratio.tsv: translation_ratio
        models/promptmono/nuscenes/dvclive/plots/metrics/pose/translation_cosine.tsv: translation_cosine
  - train/depth:
      title: Depth head at scale 0 - median depth (m), saturated sigmoid shares, auto-mask share
      template: runs_grid
      x: step
      x_label: training step
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/depth/median.tsv: median
        models/promptmono/robotcar/dvclive/plots/metrics/depth/saturated_near.tsv: saturated_near
        models/promptmono/robotcar/dvclive/plots/metrics/depth/saturated_far.tsv: saturated_far
        models/promptmono/robotcar/dvclive/plots/metrics/automask/reprojection_fraction.tsv: reprojection_fraction
        models/promptmono/nuscenes/dvclive/plots/metrics/depth/median.tsv: median
        models/promptmono/nuscenes/dvclive/plots/metrics/depth/saturated_near.tsv: saturated_near
        models/promptmono/nuscenes/dvclive/plots/metrics/depth/saturated_far.tsv: saturated_far
        models/promptmono/nuscenes/dvclive/plots/metrics/automask/reprojection_fraction.tsv: reprojection_fraction
  - train/prompt_selection:
      title: GCPA prompt selection (hard pass of the logged step)
      template: runs_grid
      x: step
      x_label: training step
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/entropy.tsv: entropy
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/entropy_max.tsv: entropy_max
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/top_weight.tsv: top_weight
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/logit_range.tsv: logit_range
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/cosine_range.tsv: cosine_range
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/scale.tsv: scale
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/scale_min.tsv: scale_min
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/scale_max.tsv: scale_max
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/entropy.tsv: entropy
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/entropy_max.tsv: entropy_max
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/top_weight.tsv: top_weight
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/logit_range.tsv: logit_range
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/cosine_range.tsv: cosine_range
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/scale.tsv: scale
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/scale_min.tsv: scale_min
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/scale_max.tsv: scale_max
  - train/prompt_path:
      title: GCPA prompt path against the feature it is added to
      template: runs_grid
      x: step
      x_label: training step
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/weights_std.tsv: weights_std
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/path_std_to_path_abs.tsv: path_std_to_path_abs
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/path_std_to_feature_std.tsv: path_std_to_feature_std
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/path_abs.tsv: path_abs
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/feature_abs.tsv: feature_abs
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/path_std.tsv: path_std
        models/promptmono/robotcar/dvclive/plots/metrics/prompt/feature_std.tsv: feature_std
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/weights_std.tsv: weights_std
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/path_std_to_path_abs.tsv: path_std_to_path_abs
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/path_std_to_feature_std.tsv: path_std_to_feature_std
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/path_abs.tsv: path_abs
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/feature_abs.tsv: feature_abs
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/path_std.tsv: path_std
        models/promptmono/nuscenes/dvclive/plots/metrics/prompt/feature_std.tsv: feature_std
  - learning_rate:
      title: Learning rate
      template: runs
      x: step
      x_label: step (depth training) or epoch (CycleGAN)
      y_label: learning rate
      y:
        models/promptmono/robotcar/dvclive/plots/metrics/lr.tsv: lr
        models/promptmono/nuscenes/dvclive/plots/metrics/lr.tsv: lr
        models/cyclegan/robotcar-night/dvclive/plots/metrics/lr.tsv: lr
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/lr.tsv: lr
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/lr.tsv: lr
  # Translation (dvclive of the gan_train stages, one point per epoch)
  - gan/adversarial:
      title: CycleGAN adversarial losses (least squares)
      template: runs
      x: step
      x_label: epoch
      y_label: GAN loss
      y:
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/G_A.tsv: G_A
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/G_B.tsv: G_B
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/D_A.tsv: D_A
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/D_B.tsv: D_B
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/G_A.tsv: G_A
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/G_B.tsv: G_B
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/D_A.tsv: D_A
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/D_B.tsv: D_B
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/G_A.tsv: G_A
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/G_B.tsv: G_B
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/D_A.tsv: D_A
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/D_B.tsv: D_B
  - gan/cycle:
      title: CycleGAN cycle and identity L1 (weighted) and the generators' total G
      template: runs
      x: step
      x_label: epoch
      y_label: loss
      y:
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/cycle_A.tsv: cycle_A
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/cycle_B.tsv: cycle_B
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/idt_A.tsv: idt_A
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/idt_B.tsv: idt_B
        models/cyclegan/robotcar-night/dvclive/plots/metrics/loss/G.tsv: G
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/cycle_A.tsv: cycle_A
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/cycle_B.tsv: cycle_B
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/idt_A.tsv: idt_A
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/idt_B.tsv: idt_B
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/loss/G.tsv: G
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/cycle_A.tsv: cycle_A
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/cycle_B.tsv: cycle_B
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/idt_A.tsv: idt_A
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/idt_B.tsv: idt_B
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/loss/G.tsv: G
  - gan/heldout:
      title: CycleGAN held-out day translated against held-out target images (0 = same statistics)
      template: runs_grid
      x: step
      x_label: epoch
      y:
        models/cyclegan/robotcar-night/dvclive/plots/metrics/heldout/hist_w1.tsv: hist_w1
        models/cyclegan/robotcar-night/dvclive/plots/metrics/heldout/luma_gap.tsv: luma_gap
        models/cyclegan/robotcar-night/dvclive/plots/metrics/heldout/saturation_gap.tsv: saturation_gap
        models/cyclegan/robotcar-night/dvclive/plots/metrics/heldout/contrast_gap.tsv: contrast_gap
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/heldout/hist_w1.tsv: hist_w1
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/heldout/luma_gap.tsv: luma_gap
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/heldout/saturation_gap.tsv: saturation_gap
        models/cyclegan/nuscenes-night/dvclive/plots/metrics/heldout/contrast_gap.tsv: contrast_gap
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/heldout/hist_w1.tsv: hist_w1
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/heldout/luma_gap.tsv: luma_gap
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/heldout/saturation_gap.tsv: saturation_gap
        models/cyclegan/nuscenes-rain/dvclive/plots/metrics/heldout/contrast_gap.tsv: contrast_gap
  # Evaluation (the evaluate stages' CSVs)
  - eval/by_condition:
      title: Depth metrics by test condition (bars - mean over the test images as in metrics/<dataset>.json; ticks - each image)
      template: by_condition
      x: condition
      x_label: test condition
      y_label: mean over the test images
      y:
        reports/robotcar_per_image.csv: [abs_rel, rmse, a1]
        reports/nuscenes_per_image.csv: [abs_rel, rmse, a1]
  - eval/by_distance:
      title: abs_rel by ground-truth distance (point size - GT pixels in the bin)
      template: by_distance
      x: bin_centre
      x_label: GT depth, bin centre (m)
      y_label: abs_rel of the bin's pixels
      y:
        reports/robotcar_abs_rel_by_distance.csv: abs_rel
        reports/nuscenes_abs_rel_by_distance.csv: abs_rel
  # Images: the synthetic world's preview, CycleGAN sample grids (held-out day | translated | cycled) per epoch,
  # depth previews (hard input above its disparity) per step; the evaluate stages add their qualitative figures
  - data/raw/synthetic/preview.png
  - models/cyclegan/robotcar-night/dvclive/plots/images
  - models/cyclegan/nuscenes-night/dvclive/plots/images
  - models/cyclegan/nuscenes-rain/dvclive/plots/images
  - models/promptmono/robotcar/dvclive/plots/images
  - models/promptmono/nuscenes/dvclive/plots/images
