#!/usr/bin/env bash
# Tables 1 and 3 on the bench world, read from their intervals (reports/bench_claims.md).
# Queues ten DVC experiments and runs them one at a time; the first renders the bench world (~20 min on
# 2 cores) and every later one restores it and the GANs from the run cache. Then bench/claims.py writes
# reports/bench_claims.md and reports/bench_claims.json from the experiments' commits.
#
#   experiments/bench_claims.sh            # ~3.5 h on 2 CPU cores (measured: reports/bench_claims.md)
#   SKIP_QUEUE=1 experiments/bench_claims.sh   # only rebuild the report from experiments already run
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"
B=(-S synth.profile=bench -S extract.robotcar.test_stride=10 -S train.profile=bench)
# every row is also scored on the day test frames translated to night / rain by the GAN (the transfer gap,
# docs/evaluation.md); only the stages gan_translate_day_test and evaluate track the param
B+=(-S eval.translated_day_test=true)
if [[ -z "${SKIP_QUEUE:-}" ]]; then
  # RobotCar (both datasets are run; bench/claims.py reads RobotCar from these rows)
  dvc exp run --queue -n b-t3-full      "${B[@]}" -S model.gcpa=true  -S loss.sd_weight=4
  dvc exp run --queue -n b-t3-baseline  "${B[@]}" -S model.gcpa=false -S loss.sd_weight=0
  dvc exp run --queue -n b-t3-with-sd   "${B[@]}" -S model.gcpa=false -S loss.sd_weight=4
  dvc exp run --queue -n b-t3-with-gcpa "${B[@]}" -S model.gcpa=true  -S loss.sd_weight=0
  # Table 1's day-only Monodepth2 row, RobotCar only (nuScenes keeps the workspace's metrics: bench/claims.py
  # recognises them as not this experiment's and leaves the row out there)
  D=(-S train.data=day -S model.gcpa=false -S loss.sd_weight=0)
  dvc exp run --queue -n b-t1-md2-day   "${B[@]}" "${D[@]}" train@robotcar evaluate@robotcar
  # Table 1's Monodepth2 + CycleGAN: the same day model (restored from the run cache) on night test images
  # translated to day by the GAN's G_B (stage gan_translate_test)
  dvc exp run --queue -n b-t1-md2-cyclegan "${B[@]}" "${D[@]}" -S eval.test_time_translation=true \
      train@robotcar evaluate@robotcar
  # nuScenes: the four Table 3 rows on the bench world's 24 training scenes per condition (216 md4all samples)
  N=(train@nuscenes evaluate@nuscenes)
  dvc exp run --queue -n b-ns-full      "${B[@]}" -S model.gcpa=true  -S loss.sd_weight=4 "${N[@]}"
  dvc exp run --queue -n b-ns-baseline  "${B[@]}" -S model.gcpa=false -S loss.sd_weight=0 "${N[@]}"
  dvc exp run --queue -n b-ns-with-sd   "${B[@]}" -S model.gcpa=false -S loss.sd_weight=4 "${N[@]}"
  dvc exp run --queue -n b-ns-with-gcpa "${B[@]}" -S model.gcpa=true  -S loss.sd_weight=0 "${N[@]}"
  dvc exp run --run-all --jobs 1
fi
python bench/claims.py
