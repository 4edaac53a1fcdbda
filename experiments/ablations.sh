#!/usr/bin/env bash
# Queue every ablation row of the paper (Tables 1, 3 and 4) as a DVC experiment, run the queue, and
# write one comparison table (reports/experiments.md). Each experiment re-runs only the stages its
# params touch (train@* and evaluate@*): the data stages are cached.
#
#   experiments/ablations.sh                 # the current train.profile (demo: minutes per row on a CPU)
#   PROFILE=bench experiments/ablations.sh   # longer synthetic runs; PROFILE=paper on real data + GPU
#   TARGETS="train@robotcar evaluate@robotcar" REPORT_ARGS="--dataset robotcar" experiments/ablations.sh
#                                            # one dataset only (the other's metrics would be the workspace's)
set -euo pipefail
cd "$(dirname "$0")/.."
PROFILE_SET=()
if [[ -n "${PROFILE:-}" ]]; then PROFILE_SET=(-S "train.profile=${PROFILE}"); fi
read -r -a TARGET_ARGS <<< "${TARGETS:-}"

queue() {  # name, then -S overrides
  local name=$1; shift
  dvc exp run --queue -n "$name" "${PROFILE_SET[@]}" "$@" "${TARGET_ARGS[@]}"
}

# Table 3 (self-distillation and GCPA, on day + translated data)
queue t3-baseline      -S model.gcpa=false -S loss.sd_weight=0
queue t3-with-sd       -S model.gcpa=false -S loss.sd_weight=4
queue t3-with-gcpa     -S model.gcpa=true  -S loss.sd_weight=0
queue t3-full          -S model.gcpa=true  -S loss.sd_weight=4
# Table 4 (prompt module design). The paper's Table 4 "GCPA" row repeats Table 3's "w/ GCPA" row digit for
# digit, so Table 4 was trained without L_sd: the rows below use sd_weight 0 and compare with t3-with-gcpa.
queue t4-pgm-pim       -S model.gcpa=true -S model.prompt=pgm_pim -S loss.sd_weight=0
queue t4-gcpa-no-cgpb  -S model.gcpa=true -S model.prompt=gcpa -S model.cgpb=false -S loss.sd_weight=0
# Table 1 train-data rows: Monodepth2 on day only / night only (baseline decoder, no L_sd)
queue t1-md2-day       -S train.data=day   -S model.gcpa=false -S loss.sd_weight=0
queue t1-md2-night     -S train.data=night -S model.gcpa=false -S loss.sd_weight=0
# Table 1/2 "v" rows: learned pose with weak velocity supervision, in the configuration that learns from
# scratch here (reports/bench_selfsup.md: translation scale 0.1, EMA teacher for L_sd, velocity from step 150)
queue t2-velocity      -S pose.source=learned -S pose.translation_scale=0.1 -S loss.sd_teacher=ema \
                       -S loss.velocity_weight=0.05 -S loss.velocity_start_step=150 \
                       -S eval.scaling=none   # metric depth: scored without median scaling

dvc exp run --run-all --jobs 1
read -r -a REPORT_EXTRA <<< "${REPORT_ARGS:-}"
.venv/bin/python -m stages report --exps "${REPORT_EXTRA[@]}" --out reports/experiments.md
