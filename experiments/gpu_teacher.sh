#!/usr/bin/env bash
# One scripted GPU call: a PPO teacher (ΔMoE by default) on g1_moves clips, then MJX evaluation,
# export and CPU-MuJoCo evaluation of the exported policy (sim-to-sim).
# Carry [".whl", ".data"]; .data/ holds the clips (copied from ../shared/data, never committed).
#   MOTIONS  clip files, word-split and globbed (default: one short dance clip); all 47 clips:
#            MOTIONS='.data/g1_moves/*/*.csv.gz' (folders with an fps.txt of 60)
#   SPLIT    a shipped split (ghost_jax/data/splits/NAME.json, e.g. g1_moves): train on its
#            training clips under .data/NAME/ (instead of MOTIONS) and evaluate the held-out
#            ones in MJX after training (${NAME}_heldout.json, and "heldout" in $NAME.json)
#   FPS      --fps, the rate of clip files that carry none (default 60, the g1_moves CSVs; a
#            clip with its own rate, e.g. a retargeted npz, keeps it); FPS= (empty): no --fps
#   NETWORK  mlp | moe | dmoe;  NAME  the run and its record (default teacher_single_clip)
#   MINUTES  the training budget, compile included;  NUM_ENVS, ITERS_PER_UPDATE
#   EVAL_EVERY  updates between MJX evaluations of every clip (the success-vs-time curve)
#   SIM2SIM=0  no CPU-MuJoCo evaluation of the exported policy in this call
#   TEACHER_FLAGS  more `ghost-jax train teacher` flags, word-split (e.g. "--init-std 0.5")
# Writes $NAME.json (with per-category metrics), ${NAME}_sim2sim.json (sim2sim.json for the
# default NAME), metrics.csv, eval.json, policy.npz, sim2sim.png and ${NAME}_run.tgz
# (teacher_run.tgz for the default NAME) into $OUT; videos are rendered off the device.
set -uo pipefail
source experiments/device_setup.sh  # LOCAL=1: a smoke run here (CPU, installed venv)
# --physics warp in TEACHER_FLAGS: MJX-Warp from the parts of experiments/warp_parts.sh
case "${TEACHER_FLAGS:-}" in *"--physics warp"*) source experiments/warp_parts.sh assemble || exit 1 ;; esac
OUT="${OUT:-$PWD/experiments/results}"
# shellcheck disable=SC2206  # word-splitting and globbing are the point
MOTIONS=(${MOTIONS:-.data/J_ShortDance16_JazzWalk.csv.gz})
HELDOUT=()
if [ -n "${SPLIT:-}" ]; then
  split_part() { python3 -c "import sys; from ghost_jax.motion.splits import load_split, split_paths
print('\n'.join(map(str, split_paths(load_split(sys.argv[1]), '.data/' + sys.argv[1], sys.argv[2]))))" "$SPLIT" "$1"; }
  mapfile -t MOTIONS < <(split_part train) && mapfile -t HELDOUT < <(split_part heldout)
  [ "${#MOTIONS[@]}" -gt 0 ] && [ "${#HELDOUT[@]}" -gt 0 ] || { echo "split $SPLIT: no clips under .data/$SPLIT"; exit 1; }
  echo "split $SPLIT: ${#MOTIONS[@]} training clips, ${#HELDOUT[@]} held out"
fi
MINUTES="${MINUTES:-7}"
NAME="${NAME:-teacher_single_clip}"
if [ "$NAME" = teacher_single_clip ]; then S2S=sim2sim ARCHIVE=teacher_run.tgz
else S2S="${NAME}_sim2sim" ARCHIVE="${NAME}_run.tgz"; fi
nvidia-smi -L 2>/dev/null
RUN="runs/$NAME"
FPS="${FPS-60}" FPS_FLAG=()
[ -n "$FPS" ] && FPS_FLAG=(--fps "$FPS")
cmd=(python3 -m ghost_jax.cli.main train teacher --out "$RUN" --motions "${MOTIONS[@]}" "${FPS_FLAG[@]}"
     --network "${NETWORK:-dmoe}" --num-envs "${NUM_ENVS:-4096}" --steps 2000000000 --minutes "$MINUTES"
     --iterations-per-update "${ITERS_PER_UPDATE:-10}" --checkpoint-every 10
     --eval-every "${EVAL_EVERY:-10}")
# shellcheck disable=SC2206
cmd+=(${TEACHER_FLAGS:-})
# A run left on this warm machine by the last call, or one that came back from an earlier call
# (.data/$ARCHIVE), continues from its checkpoint.
if [ -d "$RUN/checkpoints" ]; then cmd+=(--resume)
elif [ -f ".data/$ARCHIVE" ]; then tar xzf ".data/$ARCHIVE" && cmd+=(--resume); fi
echo "${cmd[*]}"
"${cmd[@]}" 2>&1 | grep -v "Failed to import" | tail -20
cp "$RUN/metrics.csv" "$RUN/eval.json" "$OUT/" 2>/dev/null
# The run (config, metrics, newest checkpoint) comes back as one file, to resume or distil from;
# packed first, so that a call cut short by its time limit in the evaluations below keeps it.
latest=$(ls -d "$RUN"/checkpoints/[0-9]* 2>/dev/null | sort -V | tail -1)
tar czf "$OUT/$ARCHIVE" "$RUN/config.json" "$RUN/metrics.csv" "$RUN/eval.json" "$latest"
rm -f "$RUN/heldout_eval.json"
if [ "${#HELDOUT[@]}" -gt 0 ]; then  # clips the teacher never trained on, same MJX evaluator
  python3 -m ghost_jax.cli.main eval "$RUN" --motions "${HELDOUT[@]}" --json > "$RUN/heldout_eval.json" \
    2> >(grep -v "Failed to import" | tail -3 >&2) && cp "$RUN/heldout_eval.json" "$OUT/${NAME}_heldout.json"
fi
# Sim-to-sim: export, evaluate the policy file in CPU MuJoCo on the same clips (SIM2SIM=0
# skips the MuJoCo part, e.g. in the first call of a run that continues: one CPU core plays
# the clips one after another).
python3 -m ghost_jax.cli.main export "$RUN" "$OUT/policy.npz" 2>&1 | grep -v "Failed to import" | tail -2
rm -f "$RUN/mujoco_eval.json"
if [ "${SIM2SIM:-1}" != 0 ]; then
  python3 -m ghost_jax.cli.main eval "$OUT/policy.npz" --sim mujoco --motions "${MOTIONS[@]}" --json --workers 0 \
    --out "$RUN/sim2sim" > "$RUN/mujoco_eval.json" 2>"$RUN/mujoco_eval.err"; tail -3 "$RUN/mujoco_eval.err"
  cp "$RUN/sim2sim/sim2sim.png" "$OUT/" 2>/dev/null
fi
python3 - "$RUN" "$OUT" "$NAME" "$S2S" "${cmd[*]}" <<'PY'
import csv, datetime, json, os, sys
run, out, name, s2s_name, command = sys.argv[1:]
import jax
from ghost_jax.run_log import run_wall
rows = list(csv.DictReader(open(f"{run}/metrics.csv")))
def num(x):  # metrics.csv cell -> float, or None where not measured (NaN, missing column)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if v == v else None
ev = json.load(open(f"{run}/eval.json"))
cfg = json.load(open(f"{run}/config.json"))
rec = {
    "device": jax.devices()[0].device_kind, "date": datetime.date.today().isoformat(),
    "commit": os.environ.get("GHOST_JAX_COMMIT", "unknown"), "command": command,
    "network": cfg["teacher"]["network"]["kind"], "motions": cfg["motions"],
    # the run's minutes over all its calls (resumes); call_minutes: this call's
    "train_minutes": run_wall(rows[-1]) / 60,
    "call_minutes": float(rows[-1]["wall_s"]) / 60, "env_steps": int(rows[-1]["env_steps"]),
    "steps_per_s_last": float(rows[-1]["steps_per_s"]),
    "success": ev["overall"]["success"], "e_mpjpe": ev["overall"]["e_mpjpe"],
    "e_mpkpe": ev["overall"]["e_mpkpe"], "per_category": ev.get("per_category"),
    "clips": ev["clips"],
    "heldout": (json.load(open(f"{run}/heldout_eval.json"))
                if os.path.isfile(f"{run}/heldout_eval.json") else None),
    "curve": [{k: num(r.get(k)) for k in ("wall_s", "run_wall_s", "env_steps",
                                           "episode/failure_rate", "train/reward",
                                           "env/error/mpkpe", "eval/success", "eval/e_mpjpe",
                                           "eval/e_mpkpe", "eval/completion")}
              for r in rows],
}
json.dump(rec, open(f"{out}/{name}.json", "w"), indent=1)
try:
    mj = json.loads(open(f"{run}/mujoco_eval.json").read())
    pick = lambda o: {k: o[k] for k in ("success", "e_mpjpe", "e_mpkpe")}
    s2s = {"device": rec["device"], "date": rec["date"], "commit": rec["commit"],
           "policy": f"{run} (teacher, {rec['network']}, {rec['env_steps']} env steps)",
           "clips": list(ev["clips"]), "mjx": pick(ev["overall"]), "mujoco": pick(mj["overall"]),
           "mujoco_clips": mj["clips"], "mujoco_per_category": mj.get("per_category")}
    json.dump(s2s, open(f"{out}/{s2s_name}.json", "w"), indent=1)
    print("sim2sim", json.dumps({"mjx": s2s["mjx"], "mujoco": s2s["mujoco"]}))
except Exception as err:  # the teacher record stands on its own
    print("no sim2sim record:", err)
print(json.dumps({k: rec[k] for k in ("device", "train_minutes", "env_steps", "success",
                                        "e_mpjpe", "e_mpkpe", "steps_per_s_last")}))
PY
