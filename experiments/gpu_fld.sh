#!/usr/bin/env bash
# One scripted GPU call of the FLD parts (issue 38): teachers on the 20 retargeted DeepMimic
# clips and on FLD-sampled motion, and a student conditioned on FLD latents.
#
# Data (git-ignored, never committed; carry [".whl", ".data"]): .data/deepmimic_g1/*.npz, the
# DeepMimic humanoid3d clips retargeted onto the G1, built here (CPU) before the call with
#   bash experiments/deepmimic_g1.sh ../shared/data/deepmimic .data/deepmimic_g1
# (one `ghost-jax motion retarget` per clip; retarget.jsonl keeps each clip's figures).
#
# STAGES (word-split, in this order; default "teacher"):
#   teacher  experiments/gpu_teacher.sh on the retargeted clips (NAME=$TEACHER_NAME): its
#            record, sim-to-sim and run archive, as that script writes them
#   fld      `ghost-jax train fld` on the same clips (runs/fld_deepmimic; FLD_STEPS gradient
#            steps, FLD_MINUTES, FLD_FLAGS more flags) and `fld inspect` of INSPECT_CLIP
#   sample   `ghost-jax fld sample` (SAMPLER offline|uniform|gmm, SAMPLES clips of
#            CLIP_SECONDS s) into runs/fld_samples, then gpu_teacher.sh on them
#            (NAME=teacher_fld_$SAMPLER)
#   student  `ghost-jax train student --latent runs/fld_deepmimic` from the $TEACHER_NAME
#            teacher (KIND mlp|diffusion, STUDENT_MINUTES, FLD_FALLBACK k of the online
#            fallback, STUDENT_FLAGS), its MJX evaluation, export and CPU-MuJoCo evaluation
# e.g. a first call STAGES="fld teacher", a second STAGES="sample", a third STAGES="student".
# MINUTES, NUM_ENVS, SIM2SIM, TEACHER_FLAGS go to gpu_teacher.sh as they are. Runs continue
# across calls: the teachers as gpu_teacher.sh does (.data/${NAME}_run.tgz), the FLD, sample
# and student runs from .data/fld_runs.tgz, which each call returns as $OUT/fld_runs.tgz.
# Writes $OUT/fld_gpu.json (what each stage gave). CLIPS: another clip folder (the smoke run).
# LOCAL=1: a smoke run here (CPU), as it was verified (two clips, tiny networks):
#   LOCAL=1 CLIPS=/tmp/two_clips NUM_ENVS=4 MINUTES=1 ITERS_PER_UPDATE=1 EVAL_EVERY=0 SIM2SIM=0 \
#     TEACHER_FLAGS="--network mlp --hidden 32 --rollout-steps 4 --num-epochs 1" FLD_STEPS=4 \
#     FLD_FLAGS="--window 9 --channels 2 --hidden 4 --horizon 3 --horizon-samples 2 \
#       --batch-size 4 --steps-per-update 2" SAMPLES=2 CLIP_SECONDS=1 STUDENT_MINUTES=0.5 \
#     STUDENT_FLAGS="--rollout-steps 2 --width 32 --depth 1 --num-minibatches 2 --num-epochs 1" \
#     STAGES="fld teacher sample student" OUT=/tmp/fld_out bash experiments/gpu_fld.sh
set -uo pipefail
source experiments/device_setup.sh  # LOCAL=1: a smoke run here (CPU, installed venv)
OUT="${OUT:-$PWD/experiments/results}"
CLIPS="${CLIPS:-.data/deepmimic_g1}"
TEACHER_NAME="${TEACHER_NAME:-teacher_deepmimic}"
SAMPLER="${SAMPLER:-gmm}"
read -r -a STAGES <<< "${STAGES:-teacher}"
mkdir -p "$OUT"
shopt -s nullglob
clips=("$CLIPS"/*.npz)
[ "${#clips[@]}" -gt 0 ] || { echo "no clips in $CLIPS (build them: experiments/deepmimic_g1.sh)"; exit 1; }
echo "${#clips[@]} clips in $CLIPS; stages: ${STAGES[*]}"
gj() { python3 -m ghost_jax.cli.main "$@" 2>&1 | grep -v "Failed to import"; }
[ -d runs/fld_deepmimic ] || [ ! -f .data/fld_runs.tgz ] || tar xzf .data/fld_runs.tgz
FLD=runs/fld_deepmimic
for stage in "${STAGES[@]}"; do
  case "$stage" in
    teacher)
      # FPS= : the npz clips' own rates (gpu_teacher.sh's --fps 60 would override them)
      MOTIONS="$CLIPS/*.npz" NAME="$TEACHER_NAME" FPS= bash experiments/gpu_teacher.sh ;;
    fld)
      resume=(); [ -d "$FLD/checkpoints" ] && resume=(--resume)
      # shellcheck disable=SC2086  # FLD_FLAGS is word-split on purpose
      gj train fld --out "$FLD" --motions "${clips[@]}" --steps "${FLD_STEPS:-20000}" \
        --minutes "${FLD_MINUTES:-4}" ${FLD_FLAGS:-} "${resume[@]}" | tail -4
      inspect="$CLIPS/${INSPECT_CLIP:-walk}.npz"; [ -f "$inspect" ] || inspect="${clips[0]}"
      gj fld inspect "$FLD" --motion "$inspect" --out "$OUT/fld_latents_deepmimic.png" | tail -1 ;;
    sample)
      rm -rf runs/fld_samples
      gj fld sample "$FLD" --sampler "$SAMPLER" --num "${SAMPLES:-20}" \
        --seconds "${CLIP_SECONDS:-6}" --out runs/fld_samples | tail -2
      MOTIONS="runs/fld_samples/*.npz" NAME="teacher_fld_$SAMPLER" FPS= \
        bash experiments/gpu_teacher.sh ;;
    student)
      teacher="runs/$TEACHER_NAME"
      [ -d "$teacher/checkpoints" ] || tar xzf ".data/${TEACHER_NAME}_run.tgz" \
        || { echo "no $TEACHER_NAME run (stage teacher first)"; continue; }
      run=runs/student_fld resume=(); [ -d "$run/checkpoints" ] && resume=(--resume)
      # shellcheck disable=SC2086  # STUDENT_FLAGS is word-split on purpose
      gj train student --teacher "$teacher" --latent "$FLD" --out "$run" \
        --kind "${KIND:-mlp}" --num-envs "${NUM_ENVS:-4096}" --steps 2000000000 \
        --minutes "${STUDENT_MINUTES:-4}" --iterations-per-update "${ITERS_PER_UPDATE:-10}" \
        --checkpoint-every 10 --fld-fallback "${FLD_FALLBACK:-0}" ${STUDENT_FLAGS:-} \
        "${resume[@]}" | tail -8
      gj export "$run" runs/student_fld.npz | tail -1
      rm -f runs/student_fld_mujoco.json  # SIM2SIM=0: no CPU-MuJoCo evaluation in this call
      [ "${SIM2SIM:-1}" = 0 ] || python3 -m ghost_jax.cli.main eval runs/student_fld.npz \
        --sim mujoco --motions "${clips[@]}" --json > runs/student_fld_mujoco.json \
        2> runs/student_fld_mujoco.err || tail -2 runs/student_fld_mujoco.err ;;
    *) echo "unknown stage $stage (teacher, fld, sample, student)"; exit 1 ;;
  esac
done
# The FLD, sample and student runs come back as one file (newest checkpoints), to continue from.
keep=()
for run in "$FLD" runs/student_fld; do
  [ -d "$run" ] || continue
  latest=$(ls -d "$run"/checkpoints/[0-9]* 2>/dev/null | sort -V | tail -1)
  keep+=("$run"/*.json "$run"/*.csv "$run"/*.npz ${latest:+"$latest"})
done
[ -d runs/fld_samples ] && keep+=(runs/fld_samples)
[ -f runs/student_fld_mujoco.json ] && keep+=(runs/student_fld_mujoco.json)
[ "${#keep[@]}" -gt 0 ] && tar czf "$OUT/fld_runs.tgz" "${keep[@]}" 2>/dev/null
python3 - "$OUT" "$CLIPS" "$TEACHER_NAME" "$SAMPLER" "${STAGES[*]}" <<'PY'
import csv, datetime, json, os, sys
from pathlib import Path
out, clips, teacher, sampler, stages = sys.argv[1:]
def load(p):
    try:
        return json.loads(Path(p).read_text())
    except (OSError, ValueError):
        return None
KEYS = ("success", "e_mpjpe", "e_mpkpe")
pick = lambda o: o and {k: o["overall"][k] for k in KEYS}  # an eval.json
top = lambda r: r and {k: r[k] for k in (*KEYS, "env_steps", "train_minutes")}  # a teacher record
import jax
rec = {"device": jax.devices()[0].device_kind, "date": datetime.date.today().isoformat(),
       "commit": os.environ.get("GHOST_JAX_COMMIT", "unknown"), "stages": stages.split(),
       "clips": sorted(p.name for p in Path(clips).glob("*.npz")),
       "teacher_deepmimic": top(load(f"{out}/{teacher}.json")),
       "teacher_fld_samples": top(load(f"{out}/teacher_fld_{sampler}.json"))}
fld = Path("runs/fld_deepmimic")
if (fld / "metrics.csv").exists():
    rows = list(csv.DictReader((fld / "metrics.csv").open()))
    rec["fld"] = {"config": load(fld / "config.json")["model"],
                  "gradient_steps": int(float(rows[-1]["iteration"])),
                  "loss_last": float(rows[-1]["loss"])}
samples = load("runs/fld_samples/samples.json")
if samples:
    rec["samples"] = {k: samples[k] for k in ("sampler", "seconds", "fps", "seed")}
    rec["samples"]["clips"] = len(samples["clips"])
student = Path("runs/student_fld")
if student.is_dir():
    cfg = load(student / "config.json") or {}
    rec["student_fld"] = {"mjx": pick(load(student / "eval.json")),
                          "mujoco": pick(load("runs/student_fld_mujoco.json")),
                          "kind": cfg.get("student", {}).get("kind"),
                          "fld_fallback": cfg.get("fld_fallback")}
(Path(out) / "fld_gpu.json").write_text(json.dumps(rec, indent=1))
print(json.dumps({k: v for k, v in rec.items() if k != "clips"}, default=str)[:3000])
PY
