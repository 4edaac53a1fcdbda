#!/usr/bin/env bash
# Tables 1 and 3 on the bench world with training seeds, every row from the dataset's shared pretrained
# encoder (docs/pretraining.md); bench/claims.py then writes reports/bench_claims.md from the runs.
#
#   experiments/table3.sh                              # every group below, seeds 0-4 where a group has them
#   experiments/table3.sh rc-baseline rc-full          # only these groups
#   SEEDS="0 1" experiments/table3.sh rc-with-sd       # only these seeds (of the seeds each group has)
#   DRY=1 experiments/table3.sh                        # print the commands, run nothing
#
# Each run is one `dvc exp run` in the workspace (a commit under refs/exps named after the row and seed:
# b-t3-full, b-t3-full-s1, ...), one after the other, seed by seed, so that an interrupted series still
# holds complete seeds of every group it reached. Every run sets every key that any group varies, so a run
# never inherits a setting of the run before it. A run that already exists is skipped; RERUN=1 runs it again
# under its name (the old commit is kept under refs/exps-replaced/): stages whose code, data and params did not
# change come back from DVC's run cache, so e.g. an older row is scored on conditions added to evaluate since
# without training again. (`dvc exp run --force` would instead rerun every stage upstream, the render included.)
#
# Cost on 2 CPU cores: the first run of a dataset also runs extraction, its CycleGANs, translation, pairs
# and the pretraining (pretrain.steps_factor x a row's budget); after that a row is one bench-profile
# training (600 steps) and its evaluation.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PATH"

# the bench world; every row also scored on the day test frames translated by the GAN (the transfer gap)
BENCH=(-S synth.profile=bench -S extract.robotcar.test_stride=10 -S train.profile=bench -S train.threads=2
       -S eval.translated_day_test=true)
ALL_SEEDS="0 1 2 3 4"

# group -> "experiment-name|seeds|settings" (settings: the keys this group changes from the defaults below)
declare -A GROUP=(
  # Table 3, RobotCar: the four rows
  [rc-baseline]="b-t3-baseline|$ALL_SEEDS|model.gcpa=false loss.sd_weight=0"
  [rc-with-sd]="b-t3-with-sd|$ALL_SEEDS|model.gcpa=false loss.sd_weight=4"
  [rc-with-gcpa]="b-t3-with-gcpa|$ALL_SEEDS|model.gcpa=true loss.sd_weight=0"
  [rc-full]="b-t3-full|$ALL_SEEDS|model.gcpa=true loss.sd_weight=4"
  # L_sd with the easy pass updating BatchNorm's running statistics (the former behaviour)
  [rc-with-sd-bn-update]="b-t3-with-sd-bn-update|0 1 2|model.gcpa=false loss.sd_weight=4 loss.sd_easy_batchnorm=update"
  # the baseline from scratch (no pretrained encoder), beside the pretrained rows
  [rc-baseline-scratch]="b-t3-baseline-scratch|0|model.gcpa=false loss.sd_weight=0 model.init=scratch"
  # the paper's regime: learned poses (Monodepth2 pose net), the paper's self-teacher
  [rc-baseline-learned]="b-t3-baseline-learned|0|model.gcpa=false loss.sd_weight=0 pose.source=learned"
  [rc-full-learned]="b-t3-full-learned|0|model.gcpa=true loss.sd_weight=4 pose.source=learned"
  # Table 1: the day-trained Monodepth2, on night and on night translated to day at test time
  [rc-md2-day]="b-t1-md2-day|0 1 2|model.gcpa=false loss.sd_weight=0 train.data=day"
  [rc-md2-cyclegan]="b-t1-md2-cyclegan|0 1 2|model.gcpa=false loss.sd_weight=0 train.data=day eval.test_time_translation=true"
  # Table 3, nuScenes: baseline and Full with every seed, the single-module rows with fewer
  [ns-baseline]="b-ns-baseline|$ALL_SEEDS|model.gcpa=false loss.sd_weight=0"
  [ns-full]="b-ns-full|$ALL_SEEDS|model.gcpa=true loss.sd_weight=4"
  [ns-with-sd]="b-ns-with-sd|0 1 2|model.gcpa=false loss.sd_weight=4"
  [ns-with-gcpa]="b-ns-with-gcpa|0 1 2|model.gcpa=true loss.sd_weight=0"
)
ORDER=(rc-baseline rc-full rc-with-sd rc-with-gcpa rc-with-sd-bn-update rc-baseline-scratch rc-baseline-learned
       rc-full-learned rc-md2-day rc-md2-cyclegan ns-baseline ns-full ns-with-sd ns-with-gcpa)
# every key a group varies, at its default
DEFAULTS="model.gcpa=true loss.sd_weight=4 loss.sd_easy_batchnorm=batch model.init=pretrained pose.source=gt
          train.data=translated eval.test_time_translation=false"

groups=("$@")
[[ ${#groups[@]} -eq 0 ]] && groups=("${ORDER[@]}")
for g in "${groups[@]}"; do
  [[ -n "${GROUP[$g]+x}" ]] || { echo "unknown group '$g'; groups: ${ORDER[*]}" >&2; exit 2; }
done

run_one() {  # group seed
  local g=$1 seed=$2 name seeds settings dataset
  IFS='|' read -r name seeds settings <<<"${GROUP[$g]}"
  [[ " $seeds " == *" $seed "* ]] || return 0
  [[ $seed == 0 ]] || name="$name-s$seed"
  local old
  old=$(git for-each-ref refs/exps --format='%(refname)' | grep -- "/$name\$" | head -1 || true)
  if [[ -n $old && -z "${RERUN:-}" ]]; then echo "skip $name (exists)"; return 0; fi
  dataset=robotcar; [[ $g == ns-* ]] && dataset=nuscenes
  local args=("${BENCH[@]}" -S "train.seed=$seed")
  declare -A value=()
  for kv in $DEFAULTS $settings; do value[${kv%%=*}]=${kv#*=}; done
  for k in $(printf '%s\n' "${!value[@]}" | sort); do args+=(-S "$k=${value[$k]}"); done
  echo "== $name: ${old:+(again) }dvc exp run -n $name ${args[*]} train@$dataset evaluate@$dataset"
  [[ -n "${DRY:-}" ]] && return 0
  if [[ -n $old ]]; then
    git update-ref "refs/exps-replaced/$name" "$old"
    dvc exp remove "$name"
  fi
  dvc exp run -n "$name" "${args[@]}" "train@$dataset" "evaluate@$dataset"
}

for seed in ${SEEDS:-$ALL_SEEDS}; do
  for g in "${groups[@]}"; do run_one "$g" "$seed"; done
done
[[ -n "${DRY:-}" ]] || python bench/claims.py
