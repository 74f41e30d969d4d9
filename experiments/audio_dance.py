"""Dance study in RoboPerform's spirit: beat alignment (BAS) and foot sliding of the reference
dances against their music, and the ablation table of content + style students played in CPU
MuJoCo with a song as their style.

Usage:
  python -m experiments.audio_dance --pairs PAIRS [--audio-run AUDIO_RUN]
      [--row 'LABEL=STUDENT[:alpha=A][:adapter=untrained]'] ... [--clips held_out|all|N]
      [--seconds 10] [--out experiments/results/audio_dance.json]

Reference rows (no policy; nothing trained): each clip's kinematic reference (FK of the motion
at 50 Hz) scored against the beats librosa finds in its synthetic music (``audio synth``), the
positive music and each negative kind (shifted, shuffled, other tempo): what a perfect tracker
would reach, and what music that does not fit gives. Foot skating here is the kinematic one
(sole below 5 cm); no simulator runs.

Ablation rows (one per ``--row``; need students distilled on a GPU): the student file (or
student run directory, exported on the fly) plays each clip's first ``--seconds`` in CPU
MuJoCo; its content is the clip's motion latent (its encoder's), its style the audio run's
adapter latents of the clip's first positive music, one per control step (``--alpha`` from the
row, else the student's). Row options: ``alpha=A``; ``adapter=untrained``: a randomly
initialised adapter of the audio run's size instead of the trained one ("without adapter": the
music is not aligned to the motion-latent space). RoboPerform's table from four student runs:

  --row 'full (ΔMoE teacher)=runs/student_dmoe'
  --row 'without adapter=runs/student_dmoe:adapter=untrained'
  --row 'vanilla MoE teacher=runs/student_moe'          (teacher: train teacher --network moe)
  --row 'without content=runs/student_style_only'       (train student --no-content)

(students with ``--style-source latent``; the ΔMoE teacher with ``--dmoe-groups perform``).
Per row and clip: success (no termination in the window), E_mpkpe up to the termination, BAS
(music beats, σ = 0.05 s, averaged over the music beats; the other direction beside it),
physical foot sliding (foot-floor force > 20 N at t and t + 1) and kinematic skating, all up to
the termination; the row's figures are means over clips.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from experiments.records import provenance, versions, write_record
from ghost_jax.conditioning.audio.datasets import read_manifest
from ghost_jax.conditioning.audio.features import AudioFeatureConfig, audio_features
from ghost_jax.eval.beats import BAS_SIGMA_S
from ghost_jax.eval.dance import CONTACT_FORCE, alive_steps, dance_scores, record_dance

FPS = 50.0
SCORES = ("bas", "bas_over_motion", "kinematic_skate_speed", "kinematic_skate_ratio")
ROW_SCORES = ("success", "steps", "e_mpkpe", *SCORES, "slide_speed", "slide_ratio",
              "contact_share")


def _mean(rows: list[dict], keys: tuple[str, ...]) -> dict:
    out = {}
    for k in keys:
        v = np.asarray([r[k] for r in rows if r.get(k) is not None], np.float64)
        v = v[np.isfinite(v)]
        out[k] = float(v.mean()) if len(v) else None
        out[f"{k}_std"] = float(v.std()) if len(v) else None
    return out


def pick_clips(manifest: dict, which: str, held_out: list[str] | None) -> list[str]:
    """Clip names: the audio run's held-out clips, all, or the first N (sorted)."""
    names = sorted({i["clip"] for i in manifest["items"]})
    if which == "held_out":
        if not held_out:
            raise ValueError("--clips held_out needs --audio-run (its held-out clips)")
        return [c for c in names if c in held_out]
    return names if which == "all" else names[: int(which)]


def reference_rows(pairs: Path, manifest: dict, clips: list[str], seconds: float,
                   cfg: AudioFeatureConfig, cache: Path) -> dict:
    """Per music kind: the reference motion's scores against that music (module docstring)."""
    from ghost_jax.eval.text_motion.features import clip_bodies
    from ghost_jax.motion.formats import load_motion
    from ghost_jax.robots import load_robot

    spec = load_robot(manifest["robot"])
    model = spec.mj_model()
    per_kind: dict[str, list[dict]] = {}
    bodies = {}
    for item in manifest["items"]:
        if item["clip"] not in clips:
            continue
        if item["clip"] not in bodies:
            clip = load_motion(item["motion"], spec, manifest.get("motion_fps"))
            bodies[item["clip"]] = clip_bodies(spec, clip, FPS, model)
        b = bodies[item["clip"]]
        n = min(b.num_frames, round(seconds * FPS) + 1)
        beats = audio_features(pairs / item["audio"], cfg, cache).beat_times
        beats = beats[beats < (n - 1) / FPS]
        if len(beats):
            s = dance_scores(b.body_pos[:n], b.feet_pos[:n], FPS, beats)
            per_kind.setdefault(item["kind"], []).append({"clip": item["clip"], **s})
    return {kind: {"files": len(r), **_mean(r, SCORES)} for kind, r in sorted(per_kind.items())}


def _parse_row(spec: str) -> dict:
    if "=" not in spec:
        raise ValueError(f"--row {spec!r}: expected LABEL=STUDENT[:alpha=A][:adapter=untrained]")
    label, rest = spec.split("=", 1)
    path, *opts = rest.split(":")
    row = {"label": label.strip(), "student": path, "alpha": None, "adapter": "trained"}
    for o in opts:
        k, _, v = o.partition("=")
        if k == "alpha":
            row["alpha"] = float(v)
            if not 0.0 <= row["alpha"] <= 1.0:
                raise ValueError(f"--row {spec!r}: alpha must lie in [0, 1]")
        elif k == "adapter" and v in ("trained", "untrained"):
            row["adapter"] = v
        else:
            raise ValueError(f"--row {spec!r}: unknown option {o!r} (alpha=A, adapter=untrained)")
    return row


def untrained_like(audio_run: Path, out: Path) -> Path:
    """A random adapter of ``audio_run``'s size and features (``testing.audio_run``)."""
    from ghost_jax.conditioning.audio.run import load_audio_run
    from ghost_jax.testing.audio_run import untrained_audio_run

    adapter, _, config = load_audio_run(audio_run)
    return untrained_audio_run(out, adapter.latent_dim, config["latent_run"],
                               AudioFeatureConfig(**config["features"]), adapter.width,
                               adapter.layers, adapter.heads, config["train"]["window_s"],
                               seed=1)


def play_row(row: dict, pairs: Path, manifest: dict, clips: list[str], audio_run: Path,
             seconds: float, cache: Path) -> dict:
    """The row's student on every clip with its first positive music as style."""
    from ghost_jax.cli.export import resolve_policy
    from ghost_jax.conditioning.audio.style import style_latents
    from ghost_jax.eval import mujoco_sim

    pf = resolve_policy(Path(row["student"]))
    if getattr(pf, "arch", None) is None or pf.arch.style_dim == 0:
        raise ValueError(f"{row['student']}: not a content + style student")
    per_clip = []
    for clip in clips:
        item = next(i for i in manifest["items"] if i["clip"] == clip and i["kind"] == "positive")
        lib = mujoco_sim.motion_library(
            [_load(item["motion"], pf.robot, manifest.get("motion_fps"))], pf.robot)
        runner = mujoco_sim.MujocoRunner(pf, lib)
        steps = min(int(lib.clip_length[0]) - 1, round(seconds * FPS))
        style = style_latents(audio_run, pairs / item["audio"], steps, FPS, cache)
        pad = lib.num_frames - style.latents.shape[0]
        runner.style_latents = np.pad(style.latents, ((0, pad), (0, 0)), mode="edge")
        runner.alpha = row["alpha"]
        rec = record_dance(runner, 0, steps, stop_on_done=False)
        alive = alive_steps(rec)
        term = bool(np.asarray(rec["termination"]).any())
        out = {"clip": clip, "success": float(not term), "steps": alive,
               "e_mpkpe": float(np.mean(rec["error/mpkpe"][:alive]))}
        beats = style.beat_times[style.beat_times < alive / FPS]
        if alive >= 3 and len(beats):
            out.update(dance_scores(rec["body_pos"][:alive], rec["feet_pos"][:alive], FPS,
                                    beats, rec["foot_force"][:alive]))
        per_clip.append(out)
    return {**{k: row[k] for k in ("label", "student", "alpha", "adapter")},
            "student_source": {k: pf.source.get(k) for k in ("run_dir", "iteration",
                                                             "teacher_run", "latent_run")},
            "clips": len(per_clip), **_mean(per_clip, ROW_SCORES), "per_clip": per_clip}


def _load(motion: str, robot: str, fps: float | None):
    from ghost_jax.motion.formats import load_motion
    from ghost_jax.robots import load_robot

    return load_motion(motion, load_robot(robot), fps)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=Path, required=True)
    parser.add_argument("--audio-run", type=Path, default=None)
    parser.add_argument("--row", action="append", default=[],
                        help="LABEL=STUDENT[:alpha=A][:adapter=untrained] (repeatable)")
    parser.add_argument("--clips", default=None,
                        help="held_out (default with --audio-run), all (default), or N")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--device", default="2-core dev CPU",
                        help="where it ran (MuJoCo playback and the scores run on the CPU)")
    parser.add_argument("--note", default=None, help="recorded as given (what the run is)")
    parser.add_argument("--out", type=Path, default=Path("experiments/results/audio_dance.json"))
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    rows = [_parse_row(r) for r in args.row]
    if rows and args.audio_run is None:
        raise ValueError("--row needs --audio-run (the adapter that turns music into style)")
    manifest = read_manifest(args.pairs)
    config = None
    if args.audio_run is not None:
        from ghost_jax.runs import expect_kind

        config = expect_kind(args.audio_run, "audio")
    fcfg = AudioFeatureConfig(**config["features"]) if config else AudioFeatureConfig()
    which = args.clips or ("held_out" if config else "all")
    clips = pick_clips(manifest, which, config["held_out_clips"] if config else None)
    cache = args.pairs / ".features"
    record = {
        **provenance("experiments.audio_dance", argv),
        "device": args.device, "note": args.note,
        "versions": versions(["librosa", "soundfile", "mujoco", "flax"]),
        "data": {"pairs": str(args.pairs), "clips": clips, "seconds": args.seconds,
                 "synth": manifest["config"], "motion_fps": manifest.get("motion_fps")},
        "audio_run": str(args.audio_run) if args.audio_run else None,
        "scores": {"fps": FPS, "bas_sigma_s": BAS_SIGMA_S, "bas_over": "music beats",
                   "music_beats": "librosa beat_track of the rendered music",
                   "contact_force_n": CONTACT_FORCE, "skate_speed_m_s": 0.1},
        "reference": reference_rows(args.pairs, manifest, clips, args.seconds, fcfg, cache),
    }
    ablation = []
    with tempfile.TemporaryDirectory() as tmp:
        untrained = None
        for row in rows:
            run = args.audio_run
            if row["adapter"] == "untrained":
                untrained = untrained or untrained_like(args.audio_run, Path(tmp) / "untrained")
                run = untrained
            ablation.append(play_row(row, args.pairs, manifest, clips, run, args.seconds,
                                     cache))
            print(f"{row['label']}: " + ", ".join(
                f"{k} {ablation[-1][k]:.3f}" for k in ROW_SCORES
                if ablation[-1][k] is not None))
    record["ablation"] = ablation if ablation else {
        "rows": [], "status": "not run: needs content + style students distilled on a GPU "
        "(give them with --row; see the usage in experiments/audio_dance.py)"}
    write_record(args.out, record)
    for kind, r in record["reference"].items():
        print(f"reference vs {kind} music ({r['files']} files): BAS {r['bas']:.3f}, "
              f"kinematic skate {r['kinematic_skate_speed']:.3f} m/s")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
