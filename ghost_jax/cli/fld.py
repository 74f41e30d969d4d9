"""``ghost-jax train fld ...``, ``ghost-jax fld inspect RUN --motion CLIP --out plot.png`` and
``ghost-jax fld sample RUN --sampler gmm --out DIR``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclasses.dataclass(frozen=True)
class TrainFLD:
    """Train a periodic autoencoder with Fourier latent dynamics (FLD; N = 1 is the PAE)."""

    out: Path
    """Run directory (config.json, checkpoints/, metrics.csv, theta.npz)."""
    motions: tuple[str, ...] = ()
    """Motion files (CSV, npz, pkl); empty: the built-in set. Clips shorter than H + N - 1
    frames are wrapped (5 copies, blended seams)."""
    fps: float | None = None
    """Frame rate of motion files that carry none (G1 CSVs: 60 for g1_moves)."""
    window: int = 31
    """H, frames per window (= the convolution kernel), at the 50 Hz control rate."""
    channels: int = 8
    """C, latent channels."""
    hidden: tuple[int, ...] = (32, 32)
    """Hidden convolution widths (the report: 64 64)."""
    horizon: int = 50
    """N, forecast horizon of the propagation loss (1: PAE)."""
    horizon_samples: int | None = 8
    """Window offsets per step for the N-step loss (unbiased, scaled by N/k); None: all N."""
    steps: int = 2000
    """Gradient steps in all (rounded up to whole updates); with --resume, may extend a run."""
    steps_per_update: int = 100
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 5e-4
    noise: float = 0.1
    """Std of the Gaussian noise on the standardised input window."""
    seed: int = 0
    checkpoint_every: int = 5
    """Updates between checkpoints."""
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False


@dataclasses.dataclass(frozen=True)
class FLDInspect:
    """Plot phase, frequency and amplitude of every FLD latent channel over a clip."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    motion: str
    """Motion file or built-in clip name."""
    out: Path = Path("fld_latents.png")
    fps: float | None = None
    """Frame rate of a motion file that carries none."""


@dataclasses.dataclass(frozen=True)
class FLDSample:
    """Draw latent parameters θ from a skill sampler over an FLD run's dataset θ and decode
    each into a reference clip (canonical npz, loads like any other clip; root height from the
    ground pass): motion for a teacher to track."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    out: Path
    """Folder to write fld_<sampler>_<i>.npz and samples.json (θ and phase of each clip) into."""
    sampler: Literal["offline", "uniform", "gmm"] = "gmm"
    """offline: dataset θ; uniform: U[min, max]; gmm: a GMM fitted to the dataset θ."""
    num: int = 8
    """Clips to write."""
    seconds: float = 4.0
    """Length of each clip."""
    components: int = 8
    """GMM components (gmm)."""
    widen: int = 0
    """Curriculum expansions applied before drawing (uniform range or GMM variances x1.25 each,
    at most 5)."""
    seed: int = 0


def run_train_fld(cmd: TrainFLD) -> int:
    from ghost_jax.conditioning.fld.run import FLDRunConfig, train_fld
    from ghost_jax.conditioning.fld.train import FLDTrainConfig

    train = FLDTrainConfig(
        horizon=cmd.horizon, horizon_samples=cmd.horizon_samples, batch_size=cmd.batch_size,
        learning_rate=cmd.learning_rate, weight_decay=cmd.weight_decay, noise=cmd.noise,
        steps=cmd.steps, steps_per_update=cmd.steps_per_update)
    cfg = FLDRunConfig(window=cmd.window, channels=cmd.channels, hidden=cmd.hidden, train=train,
                       motions=cmd.motions, motion_fps=cmd.fps, seed=cmd.seed,
                       checkpoint_every=cmd.checkpoint_every)
    train_fld(cfg, cmd.out, resume=cmd.resume, max_minutes=cmd.minutes)
    print(f"FLD run in {cmd.out}")
    return 0


def run_fld_inspect(cmd: FLDInspect) -> int:
    from ghost_jax.conditioning.fld.latent_plot import clip_latents, plot_latents
    from ghost_jax.conditioning.fld.run import load_fld_run
    from ghost_jax.motion.library import DEFAULT_FPS, build_library, load_clips
    from ghost_jax.robots import load_robot

    model, params, config = load_fld_run(cmd.run_dir)
    spec = load_robot(config["robot"])
    lib = build_library(load_clips(spec, (cmd.motion,), cmd.fps), spec, DEFAULT_FPS)
    latents = clip_latents(model, params, lib, 0)
    path = plot_latents(latents, cmd.out, f"FLD latents of {lib.clip_names[0]}")
    mean_f = latents["f"].mean(0)
    print(f"{path}: {latents['time'].shape[0]} windows; mean frequency per channel (Hz): "
          + " ".join(f"{v:.2f}" for v in mean_f))
    return 0


def run_fld_sample(cmd: FLDSample) -> int:
    import json

    from ghost_jax.conditioning.fld.sample_motion import sample_motions
    from ghost_jax.motion.formats import save_canonical
    from ghost_jax.robots import load_robot
    from ghost_jax.runs import read_run_config

    spec = load_robot(read_run_config(cmd.run_dir)["robot"])
    drawn = sample_motions(cmd.run_dir, cmd.sampler, cmd.num, cmd.seconds, cmd.seed,
                           cmd.components, cmd.widen)
    cmd.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for clip, theta, phase in zip(drawn.clips, drawn.theta, drawn.phase, strict=True):
        path = save_canonical(clip, cmd.out / f"{clip.name}.npz", spec)
        rows.append({"file": path.name, "theta": theta.tolist(), "phase": phase.tolist()})
    manifest = {"run": str(Path(cmd.run_dir).resolve()), "sampler": cmd.sampler,
                "seconds": cmd.seconds, "fps": drawn.clips[0].fps, "seed": cmd.seed,
                "widen": cmd.widen, "clips": rows}
    (cmd.out / "samples.json").write_text(json.dumps(manifest, indent=1))
    f = drawn.theta[:, : drawn.theta.shape[1] // 3]
    print(f"{len(rows)} clips of {cmd.seconds:g} s in {cmd.out} (samples.json); mean frequency "
          f"per channel (Hz): " + " ".join(f"{v:.2f}" for v in f.mean(0)))
    return 0
