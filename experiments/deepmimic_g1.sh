#!/usr/bin/env bash
# Build .data/deepmimic_g1/: the 20 DeepMimic humanoid3d clips retargeted onto the G1 with
# `ghost-jax motion retarget` (keypoint IK, ground pass), one canonical npz per clip (its fps
# inside, so no --fps is needed to load them), and retarget.jsonl with each clip's figures.
# Run it here (CPU, a few seconds a clip), before a GPU call that carries .data:
#   bash experiments/deepmimic_g1.sh [SRC] [DST]
# SRC: the DeepMimic folder (default ../shared/data/deepmimic beside the checkout, never
# committed);
# DST: default .data/deepmimic_g1 (git-ignored). Clips already in DST are kept.
set -euo pipefail
SRC="${1:-../shared/data/deepmimic}"
DST="${2:-.data/deepmimic_g1}"
PY="${PYTHON:-python3}"
mkdir -p "$DST"
shopt -s nullglob
clips=("$SRC"/humanoid3d_*.txt)
[ "${#clips[@]}" -gt 0 ] || { echo "no humanoid3d_*.txt clips in $SRC"; exit 1; }
n=0
for src in "${clips[@]}"; do
  name=$(basename "$src" .txt)
  [ "$name" = humanoid3d_character ] && continue
  out="$DST/${name#humanoid3d_}.npz"
  n=$((n + 1))
  [ -f "$out" ] && continue
  "$PY" -m ghost_jax.cli.main motion retarget "$src" --out "$out" --json 2>/dev/null \
    | "$PY" -c "import json, sys; print(json.dumps(json.load(sys.stdin)))" >> "$DST/retarget.jsonl" \
    || { echo "retargeting $src failed"; exit 1; }
  echo "$out"
done
echo "$n clips in $DST"
