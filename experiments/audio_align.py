"""Audio -> motion alignment study: an audio run's held-out retrieval, the beat alignment of the
synthetic pairs (positives against each negative kind) and a plot of one clip's motion beats
against its music's beats.

Usage: python -m experiments.audio_align --run AUDIO_RUN --pairs PAIRS_DIR
           [--out experiments/results/audio_align.json] [--plot PNG] [--clip NAME]

BAS (``ghost_jax.eval.beats``) averages over the music beats, sigma 0.05 s, beats in seconds
(the pairs' control rate is 50 Hz): once with the beats the music was made on (the manifest's)
and once with the beats librosa's tracker finds in the rendered audio (``features.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from experiments.records import provenance, versions, write_record
from ghost_jax.conditioning.audio.datasets import read_manifest
from ghost_jax.conditioning.audio.features import AudioFeatureConfig, audio_features
from ghost_jax.eval.beats import BAS_SIGMA_S, beat_alignment_score, kinetic_speed
from ghost_jax.runs import expect_kind


def bas_table(pairs: Path, cfg: AudioFeatureConfig, cache: Path) -> dict:
    """Mean (and std over clips) BAS per kind, from the designed and the detected beats."""
    manifest = read_manifest(pairs)
    rows: dict[str, dict[str, list[float]]] = {}
    for item in manifest["items"]:
        kind = item["kind"]
        detected = audio_features(pairs / item["audio"], cfg, cache).beat_times
        r = rows.setdefault(kind, {"designed": [], "detected": []})
        r["designed"].append(beat_alignment_score(item["music_beats"], item["motion_beats"]))
        r["detected"].append(beat_alignment_score(detected, item["motion_beats"]))
    out = {}
    for kind, r in rows.items():
        out[kind] = {"files": len(r["designed"])}
        for src, v in r.items():
            out[kind] |= {f"{src}_mean": float(np.mean(v)), f"{src}_std": float(np.std(v))}
    return out


def held_out_by_step(run: Path, pairs: Path, cache: Path) -> list[dict]:
    """Held-out R@k of every checkpoint the run kept (how retrieval moved during training)."""
    import orbax.checkpoint as ocp

    from ghost_jax.conditioning.audio.run import evaluate_retrieval, load_audio_run, run_paired_set
    from ghost_jax.conditioning.audio.train import AdapterTrainConfig

    adapter, state, config = load_audio_run(run)
    data = run_paired_set(config, pairs, str(cache))
    tcfg = AdapterTrainConfig(**config["train"])
    fps = AudioFeatureConfig(**config["features"]).fps
    rows = []
    with ocp.CheckpointManager((run / "checkpoints").resolve()) as mgr:
        for step in sorted(mgr.all_steps()):
            restored = mgr.restore(step, args=ocp.args.StandardRestore(state))
            r = evaluate_retrieval(adapter, restored.params, data, config["held_out_clips"],
                                   tcfg, fps)
            rows.append({"step": step, **{k: r[k] for k in ("R@1", "R@5", "R@10",
                                                             "median_rank")}})
    return rows


def plot_clip(pairs: Path, clip: str, cfg: AudioFeatureConfig, cache: Path, out: Path,
              seconds: float = 12.0) -> None:
    """Kinetic speed with the motion beats, the positive music's onset envelope and beats."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ghost_jax.conditioning.latent_run import library_of

    manifest = read_manifest(pairs)
    items = {i["kind"] + str(i["variant"]): i for i in manifest["items"] if i["clip"] == clip}
    if "positive0" not in items:
        raise ValueError(f"{pairs}: no positive music for clip {clip!r}")
    pos = items["positive0"]
    lib = library_of(manifest["robot"], (pos["motion"],), manifest["motion_fps"])
    speed = kinetic_speed(np.asarray(lib.frames.body_pos), lib.fps)
    f = audio_features(pairs / pos["audio"], cfg, cache)
    t_m = np.arange(len(speed)) / lib.fps
    t_a = np.arange(len(f.onset_env)) / f.fps
    fig, ax = plt.subplots(figsize=(9, 3))
    keep = t_m < seconds
    ax.plot(t_m[keep], speed[keep], color="tab:blue", lw=1, label="mean body speed (m/s)")
    for i, b in enumerate(b for b in pos["motion_beats"] if b < seconds):
        ax.axvline(b, color="tab:blue", lw=0.8, ls="--", label="motion beats" if i == 0 else None)
    ax2 = ax.twinx()
    keep_a = t_a < seconds
    ax2.plot(t_a[keep_a], f.onset_env[keep_a], color="tab:orange", lw=0.8, alpha=0.7,
             label="music onset envelope")
    beats = f.beat_times[f.beat_times < seconds]
    ax2.plot(beats, np.full(len(beats), 1.05), "v", color="tab:red", ms=6,
             label="music beats (librosa)")
    neg = items.get("shifted0")
    if neg is not None:
        nb = [b for b in neg["music_beats"] if b < seconds]
        ax2.plot(nb, np.full(len(nb), 1.15), "x", color="gray", ms=5,
                 label="shifted negative's beats")
    ax2.set_ylim(0, 1.25)
    ax.set_xlabel("time (s)")
    ax.set_title(f"{clip}: motion beats (speed minima) vs beats of its synthetic music "
                 f"({pos['timbre']})", fontsize=9)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=6, loc="center left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--pairs", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("experiments/results/audio_align.json"))
    parser.add_argument("--plot", type=Path, default=Path("experiments/results/audio_beats.png"))
    parser.add_argument("--clip", default=None, help="clip to plot (default: first held out)")
    parser.add_argument("--train-command", default=None,
                        help="the command that trained the run (recorded as given)")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    config = expect_kind(args.run, "audio")
    retrieval = json.loads((args.run / "retrieval.json").read_text())
    fcfg = AudioFeatureConfig(**config["features"])
    cache = args.pairs / ".features"
    latent = json.loads((Path(config["latent_run"]) / "config.json").read_text())
    manifest = read_manifest(args.pairs)
    record = {
        **provenance("experiments.audio_align", argv),
        "train_command": args.train_command, "run_dir": str(args.run),
        "device": "2-core dev CPU",
        "versions": versions(["librosa", "soundfile", "flax", "optax"]),
        "data": {"motions": sorted({i["motion"] for i in manifest["items"]}),
                 "clips": len({i["clip"] for i in manifest["items"]}),
                 "source": "g1_moves dance clips (CC-BY-4.0), 60 fps, library at 50 Hz",
                 "synth": manifest["config"], "files": len(manifest["items"])},
        "latent_run": {k: latent[k] for k in ("ae", "train", "fps")},
        "adapter": config["adapter"], "train": config["train"],
        "held_out_clips": config["held_out_clips"],
        "retrieval": retrieval,
        "held_out_by_step": held_out_by_step(args.run, args.pairs, cache),
        "bas": {"sigma_s": BAS_SIGMA_S, "over": "music beats", "fps": fcfg.fps,
                "by_kind": bas_table(args.pairs, fcfg, cache)},
    }
    write_record(args.out, record)
    clip = args.clip or config["held_out_clips"][0]
    plot_clip(args.pairs, clip, fcfg, cache, args.plot)
    held = retrieval["held_out"]
    print(json.dumps({k: held[k] for k in held}, indent=1))
    print(json.dumps(record["bas"]["by_kind"], indent=1))
    print(f"wrote {args.out} and {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
