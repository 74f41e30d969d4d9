#!/usr/bin/env bash
# One scripted GPU call: distil a teacher run into the diffusion and/or the MLP student (DAgger),
# evaluate them in MJX (with the latent-noise sweep σ = 0 … 0.5) and in CPU MuJoCo, and write
# student_distill.json (+ noise_sweep.png) into $OUT.
#
# Needs the teacher run that experiments/gpu_teacher.sh returns and the clips, both in .data/
# (git-ignored, never committed); carry [".whl", ".data"]. TEACHER names the teacher run
# (default teacher_single_clip, from .data/teacher_run.tgz; any other NAME of gpu_teacher.sh from
# .data/${TEACHER}_run.tgz, e.g. TEACHER=teacher_g1_moves); CLIPS the student's clips,
# word-split and globbed (a subset of the teacher's, default its single clip). The teacher is
# evaluated in MJX on exactly those clips, so the record compares like with like:
#   GHOST_JAX_COMMIT=<sha> MINUTES=3 STUDENTS="diffusion mlp" bash experiments/gpu_student.sh
# MINUTES is each student's wall-clock budget in this call (compile included); STUDENTS the
# students it trains (the record reports every student run present), each a name KIND or
# KIND_TAG (KIND diffusion or mlp; run runs/student_NAME) whose own flags, if any, are in
# FLAGS_NAME, e.g. STUDENTS="diffusion diffusion_base" FLAGS_diffusion_base="--learning-rate
# 1e-4 --num-minibatches 4" (after STUDENT_FLAGS, which every student gets). Runs continue across
# calls: what a warm machine still holds, else the student_runs.tgz an earlier call returned
# (put it in .data/); this call returns the latent and student runs (config, metrics, newest
# checkpoint) as $OUT/student_runs.tgz. LOCAL=1 runs it here (CPU) as a smoke test, with
# NUM_ENVS small. STUDENT_FLAGS: more `ghost-jax train student` flags, word-split (e.g.
# "--learning-rate 3e-4 --beta-start 0.5 --beta-iterations 20 --history 15"). A student run
# made before StudentConfig.history and proprio normalisation resumes as it was trained (the
# teacher's history, raw proprio): leave its student_runs.tgz out for a fresh 15-frame,
# normalised student.
set -uo pipefail
source experiments/device_setup.sh  # LOCAL=1: a smoke run here (CPU, installed venv)
OUT="${OUT:-$PWD/experiments/results}"
# shellcheck disable=SC2206  # word-splitting and globbing are the point
CLIPS=(${CLIPS:-.data/J_ShortDance16_JazzWalk.csv.gz})
MINUTES="${MINUTES:-3}"
NUM_ENVS="${NUM_ENVS:-4096}"
read -r -a STUDENTS <<< "${STUDENTS:-diffusion mlp}"
nvidia-smi -L 2>/dev/null
TEACHER_NAME="${TEACHER:-teacher_single_clip}" TEACHER="runs/${TEACHER:-teacher_single_clip}"
ARCHIVE=".data/${TEACHER_NAME}_run.tgz"
[ "$TEACHER_NAME" = teacher_single_clip ] && ARCHIVE=.data/teacher_run.tgz
# The teacher left on this warm machine by gpu_teacher.sh, else the archive it returned.
[ -d "$TEACHER/checkpoints" ] || tar xzf "$ARCHIVE" \
  || { echo "no teacher run (run gpu_teacher.sh first)"; exit 1; }
# Latent and student runs of an earlier call, where this machine does not hold them.
[ -d runs/latent ] || [ ! -f .data/student_runs.tgz ] || tar xzf .data/student_runs.tgz
gj() { python3 -m ghost_jax.cli.main "$@" 2>&1 | grep -v "Failed to import"; }
# The teacher in MJX on the students' clips, once per teacher and clip set (a warm machine's
# teacher results of other clips are dropped).
printf '%s\n' "$TEACHER_NAME" "${CLIPS[@]}" > runs/clips_now.txt
cmp -s runs/clips_now.txt runs/teacher_clips.txt \
  || rm -f runs/teacher_clips_eval.json runs/teacher_mujoco.json
mv runs/clips_now.txt runs/teacher_clips.txt
[ -f runs/teacher_clips_eval.json ] || python3 -m ghost_jax.cli.main eval "$TEACHER" \
  --motions "${CLIPS[@]}" --json > runs/teacher_clips_eval.json 2> runs/teacher_clips_eval.err \
  || tail -3 runs/teacher_clips_eval.err

[ -f runs/latent/config.json ] \
  || gj train latent --out runs/latent --motions "${CLIPS[@]}" --fps 60 --steps "${LATENT_STEPS:-3000}" \
  | tail -2
for name in "${STUDENTS[@]}"; do
  run="runs/student_$name" resume=() own="FLAGS_$name"
  [ -d "$run/checkpoints" ] && resume=(--resume)
  # shellcheck disable=SC2086  # STUDENT_FLAGS and FLAGS_NAME are word-split on purpose
  gj train student --teacher "$TEACHER" --latent runs/latent --out "$run" \
    --motions "${CLIPS[@]}" --fps 60 --kind "${name%%_*}" --num-envs "$NUM_ENVS" \
    --steps 2000000000 --minutes "$MINUTES" --iterations-per-update "${ITERS_PER_UPDATE:-10}" \
    --checkpoint-every 10 --noise-sweep ${STUDENT_FLAGS:-} ${!own:-} "${resume[@]}" | tail -12
done
# Sim-to-sim: the students of this call (and the teacher, once per run) exported and played in
# CPU MuJoCo on the clips (one process per clip, side by side; MUJOCO_SECONDS at most each, so
# that the record below is still written inside the call's limit).
played=("${STUDENTS[@]/#/student_}")
[ -f runs/teacher_mujoco.json ] || played=(teacher "${played[@]}")
for who in "${played[@]}"; do
  src="runs/$who"; [ "$who" = teacher ] && src="$TEACHER"
  gj export "$src" "runs/$who.npz" | tail -1
  timeout "${MUJOCO_SECONDS:-300}" python3 -m ghost_jax.cli.main eval "runs/$who.npz" \
    --sim mujoco --motions "${CLIPS[@]}" --json --workers 0 \
    > "runs/${who}_mujoco.json" 2> "runs/${who}_mujoco.err" || tail -2 "runs/${who}_mujoco.err"
done
# The runs come back as one file (newest checkpoint of each student, to continue from, and the
# exported policy files, to play or evaluate elsewhere).
keep=(runs/latent runs/*_mujoco.json runs/*.npz runs/teacher_clips_eval.json runs/teacher_clips.txt)
for run in runs/student_*/; do
  run="${run%/}" latest=$(ls -d "$run"/checkpoints/[0-9]* 2>/dev/null | sort -V | tail -1)
  keep+=("$run"/*.json "$run"/metrics.csv ${latest:+"$latest"})
done
tar czf "$OUT/student_runs.tgz" --exclude='*/tb' "${keep[@]}" 2>/dev/null
python3 - "$OUT" <<'PY'
import csv, datetime, json, os, sys
from pathlib import Path
out = Path(sys.argv[1])
pick = lambda o: {k: o[k] for k in ("success", "e_mpjpe", "e_mpkpe", "e_mpkpe_local")}
def load(p):
    try:
        return json.loads(Path(p).read_text())
    except (OSError, ValueError) as err:
        print(f"missing {p}: {err}")
        return None
def sim(who, mjx_eval):
    mj = load(f"runs/{who}_mujoco.json")
    return {"mjx": pick(mjx_eval["overall"]) if mjx_eval else None,
            "mujoco": pick(mj["overall"]) if mj else None}
import jax
from ghost_jax.run_log import run_wall
rec = {"device": jax.devices()[0].device_kind, "date": datetime.date.today().isoformat(),
       "commit": os.environ.get("GHOST_JAX_COMMIT", "unknown"),
       "command": " ".join(
           [f"{k}='{v}'" for k, v in sorted(os.environ.items())
            if k in ("MINUTES", "STUDENTS", "STUDENT_FLAGS", "TEACHER", "CLIPS", "NUM_ENVS")
            or k.startswith("FLAGS_")] + ["bash experiments/gpu_student.sh"]),
       "teacher": sim("teacher", load("runs/teacher_clips_eval.json")),
       "teacher_run": os.environ.get("TEACHER", "teacher_single_clip"),
       "clips": os.environ.get("CLIPS", ".data/J_ShortDance16_JazzWalk.csv.gz")}
sweeps = []
names = sorted(p.name.removeprefix("student_") for p in Path("runs").glob("student_*")
               if p.is_dir())
for kind in ("diffusion", "mlp"):
    if kind not in names:
        rec[kind] = None  # not trained yet
for kind in names:  # a student run per name: KIND or KIND_TAG
    run = Path(f"runs/student_{kind}")
    cfg, ev, sweep = (load(run / n) for n in ("config.json", "eval.json", "noise_sweep.json"))
    metrics = run / "metrics.csv"
    rows = list(csv.DictReader(metrics.open())) if metrics.exists() else []
    minutes = run_wall(rows[-1]) / 60 if rows else 0.0
    rec[kind] = {**sim(f"student_{kind}", ev), "config": cfg and cfg["student"],
                 "iterations": ev and ev.get("iteration"), "env_steps": ev and ev.get("env_steps"),
                 "train_minutes": minutes, "metrics_rows": len(rows)}
    if sweep:
        sweeps += [{"student": kind, "sigma": r["sigma"], **pick(r["overall"])}
                   for r in sweep["results"]]
rec["noise_sweep"] = sweeps
(out / "student_distill.json").write_text(json.dumps(rec, indent=1))
print(json.dumps({k: rec[k] for k in ("teacher", *names)}, default=str)[:4000])
if sweeps:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, key, label in zip(axes, ("success", "e_mpkpe"), ("MJX success", "MJX E_mpkpe (m)")):
        for kind in names:
            pts = [(r["sigma"], r[key]) for r in sweeps if r["student"] == kind]
            if pts:
                ax.plot(*zip(*pts), marker="o", label=f"{kind} student")
        ax.set(xlabel="latent noise σ", ylabel=label)
    axes[0].set(ylim=(-0.02, 1.02), title="student robustness to latent noise")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "noise_sweep.png", dpi=120)
PY
for run in runs/student_*/; do
  [ -f "$run/metrics.csv" ] && cp "$run/metrics.csv" "$OUT/$(basename "$run")_metrics.csv"
done
[ -f "$OUT/student_distill.json" ]  # the call's status: the record was written
