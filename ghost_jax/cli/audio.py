"""``ghost-jax audio features|synth`` and ``ghost-jax train audio``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import tyro


@dataclasses.dataclass(frozen=True)
class Features:
    """Frames, feature width, tempo and beats of an audio file at the 50 Hz control rate."""

    path: Annotated[Path, tyro.conf.Positional]
    sample_rate: int = 22050
    """Audio is resampled to this (Hz); a whole number of samples per 50 Hz frame."""
    n_mels: int = 64
    cache_dir: Path | None = None
    """Cache the features here (content + settings hash -> npz)."""
    json: bool = False


@dataclasses.dataclass(frozen=True)
class Synth:
    """Synthesise music on each dance clip's kinematic beats (and negatives), with a manifest."""

    motions: tuple[str, ...]
    """Motion files (CSV, npz, pkl)."""
    out: Path
    """Folder for the wav files and manifest.json."""
    fps: float | None = None
    """Frame rate of motion files that carry none (g1_moves CSVs: 60)."""
    variants: int = 2
    """Positive variants per clip (each its own timbre, key and timing jitter)."""
    negatives: tuple[str, ...] = ("shifted", "shuffled", "tempo")
    seed: int = 0
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class TrainAudio:
    """Train the audio adapter (temporal transformer, InfoNCE) against a latent run's latents."""

    latent_run: Path
    """Latent run directory (``ghost-jax train latent``) whose latents the audio is aligned to."""
    pairs: Path
    """Paired music folder (``ghost-jax audio synth``: manifest.json + wav files)."""
    out: Path
    """Run directory (config.json, checkpoints/, metrics.csv, tb/, retrieval.json)."""
    layers: int = 6
    width: int = 128
    heads: int = 4
    steps: int = 2000
    steps_per_update: int = 50
    batch_size: int = 64
    learning_rate: float = 3e-4
    temperature: float = 0.1
    window_s: float = 4.0
    """Window length (s; 2-5 s)."""
    hop_s: float = 1.0
    """Stride of the evaluation windows (s)."""
    crop_stride: int = 1
    """Training crops start at every N-th control step (random crops)."""
    pool_frames: int = 5
    """Control steps averaged per bin of a window embedding."""
    held_out_fraction: float = 0.2
    """Share of the clips held out (whole clips) for the retrieval evaluation."""
    seed: int = 0
    cache_dir: Path | None = None
    """Audio feature cache (default: <pairs>/.features)."""
    checkpoint_every: int = 5
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False


@dataclasses.dataclass(frozen=True)
class Evaluate:
    """Re-evaluate an audio run's held-out retrieval (rewrites its retrieval.json)."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    pairs: Path | None = None
    """Paired music folder with the run's clips (default: the run's own)."""
    cache_dir: Path | None = None
    """Audio feature cache (default: <pairs>/.features)."""


AudioCommand = (
    Annotated[Features, tyro.conf.subcommand("features")]
    | Annotated[Synth, tyro.conf.subcommand("synth")]
    | Annotated[Evaluate, tyro.conf.subcommand("eval")]
)


def _print_retrieval(result: dict) -> None:
    held = result["held_out"]
    print(f"held-out audio->motion retrieval ({held['queries']} queries, {held['gallery']} "
          f"windows of {held['clips']} clips): "
          + ", ".join(f"R@{k} {held[f'R@{k}']:.3f} (chance {held[f'chance@{k}']:.3f})"
                      for k in (1, 5, 10)))


def run_features(cmd: Features) -> int:
    from ghost_jax.conditioning.audio.features import AudioFeatureConfig, audio_features

    cfg = AudioFeatureConfig(sample_rate=cmd.sample_rate, n_mels=cmd.n_mels)
    f = audio_features(cmd.path, cfg, cmd.cache_dir)
    record = {"file": str(cmd.path), "frames": int(f.features.shape[0]),
              "features": int(f.features.shape[1]), "fps": f.fps,
              "duration_s": round(f.duration, 3), "tempo_bpm": round(f.tempo, 2),
              "beats": len(f.beat_frames), "onsets": len(f.onset_frames)}
    if cmd.json:
        print(json.dumps(record, indent=1))
    else:
        print(f"{cmd.path}: {record['frames']} frames x {record['features']} features at "
              f"{f.fps:g} Hz ({record['duration_s']} s), tempo {record['tempo_bpm']} BPM, "
              f"{record['beats']} beats, {record['onsets']} onsets")
    return 0


def run_synth(cmd: Synth) -> int:
    from ghost_jax.conditioning.audio.synth import SynthConfig, synthesize_motions

    cfg = SynthConfig(variants=cmd.variants, negatives=cmd.negatives, seed=cmd.seed)
    manifest = synthesize_motions(cmd.motions, cmd.fps, cmd.out, cfg, cmd.robot)
    print(f"{len(manifest['items'])} music files for {len(cmd.motions)} clips in {cmd.out} "
          f"(manifest.json)")
    return 0


def run_evaluate(cmd: Evaluate) -> int:
    import json as _json

    from ghost_jax.conditioning.audio.run import evaluate_run

    pairs = cmd.pairs or Path(_json.loads((cmd.run_dir / "config.json").read_text())["pairs"])
    cache = cmd.cache_dir if cmd.cache_dir is not None else pairs / ".features"
    _print_retrieval(evaluate_run(cmd.run_dir, pairs, str(cache)))
    return 0


def run(cmd: Features | Synth | Evaluate) -> int:
    """``ghost-jax audio ...``."""
    if isinstance(cmd, Features):
        return run_features(cmd)
    return run_synth(cmd) if isinstance(cmd, Synth) else run_evaluate(cmd)


def run_train_audio(cmd: TrainAudio) -> int:
    from ghost_jax.conditioning.audio.run import AudioRunConfig, train_audio
    from ghost_jax.conditioning.audio.train import AdapterTrainConfig

    train = AdapterTrainConfig(steps=cmd.steps, steps_per_update=cmd.steps_per_update,
                               batch_size=cmd.batch_size, learning_rate=cmd.learning_rate,
                               temperature=cmd.temperature, window_s=cmd.window_s,
                               hop_s=cmd.hop_s, crop_stride=cmd.crop_stride,
                               pool_frames=cmd.pool_frames)
    cache = cmd.cache_dir if cmd.cache_dir is not None else cmd.pairs / ".features"
    cfg = AudioRunConfig(width=cmd.width, layers=cmd.layers, heads=cmd.heads, train=train,
                         held_out_fraction=cmd.held_out_fraction, seed=cmd.seed,
                         checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes,
                         cache_dir=str(cache))
    _, _, result = train_audio(cfg, cmd.latent_run, cmd.pairs, cmd.out, resume=cmd.resume)
    _print_retrieval(result)
    print(f"run directory: {cmd.out} (config.json, checkpoints/, metrics.csv, retrieval.json)")
    return 0
