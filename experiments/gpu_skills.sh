#!/usr/bin/env bash
# One scripted GPU call of the LaCoLoco study (experiments/skills_g1.py): the four skill variants
# (ASE+GAN, ASE+DRAIL, each with and without CaT), then a reach HLC on each, and
# experiments/results/lacoloco.json (reach error, foot-force violations/min, diversity,
# discriminator-reward smoothness) in $OUT.
# Carry [".whl", ".data"]; .data/ holds the clips (from ../shared/data, never committed).
#   MOTIONS        clip files, word-split and globbed (default: '.data/g1_moves/*/*.csv.gz', fps 60)
#   STAGES         "skills hlc" (default), or one of them: a call of 10 minutes fits about
#                  4 x SKILL_MINUTES (+ 4 x HLC_MINUTES), compiles included
#   SKILL_MINUTES, HLC_MINUTES  each run's budget in this call;  NUM_ENVS;  VARIANTS
# Runs continue across calls: what a warm machine holds under runs/lacoloco, else the
# .data/lacoloco_runs.tgz an earlier call returned ($OUT/lacoloco_runs.tgz, newest checkpoints).
# LOCAL=1 runs it here (CPU) at smoke size.
set -uo pipefail
source experiments/device_setup.sh  # LOCAL=1: a smoke run here (CPU, installed venv)
OUT="${OUT:-$PWD/experiments/results}"
RUNS=runs/lacoloco
nvidia-smi -L 2>/dev/null
[ -d "$RUNS" ] || { [ -f .data/lacoloco_runs.tgz ] && tar xzf .data/lacoloco_runs.tgz; }
# shellcheck disable=SC2206  # word-splitting and globbing are the point
MOTIONS=(${MOTIONS:-.data/g1_moves/*/*.csv.gz})
read -r -a STAGE_LIST <<< "${STAGES:-skills hlc}"
read -r -a VARIANT_LIST <<< "${VARIANTS:-ase_gan ase_drail ase_gan_cat ase_drail_cat}"
cmd=(python3 -m experiments.skills_g1 --out "$OUT/lacoloco.json" --runs "$RUNS" --resume
     --variants "${VARIANT_LIST[@]}" --stages "${STAGE_LIST[@]}"
     --skill-minutes "${SKILL_MINUTES:-1.5}" --hlc-minutes "${HLC_MINUTES:-0.75}"
     --num-envs "${NUM_ENVS:-4096}")
if [ -n "${LOCAL:-}" ]; then cmd+=(--local)
elif [ "${#MOTIONS[@]}" -gt 0 ] && [ -e "${MOTIONS[0]}" ]; then cmd+=(--motions "${MOTIONS[@]}" --fps 60); fi
echo "${cmd[*]}"
"${cmd[@]}" 2>&1 | grep -v "Failed to import" | tail -30
# the runs come back as one file (config, metrics, newest checkpoint of each), to continue from
files=()
for run in "$RUNS"/*/*; do
  [ -f "$run/config.json" ] || continue
  files+=("$run/config.json")
  [ -f "$run/metrics.csv" ] && files+=("$run/metrics.csv")
  latest=$(ls -d "$run"/checkpoints/[0-9]* 2>/dev/null | sort -V | tail -1)
  [ -n "$latest" ] && files+=("$latest")
done
[ "${#files[@]}" -gt 0 ] && tar czf "$OUT/lacoloco_runs.tgz" "${files[@]}"
