"""A text2motion run as the evaluator's ``generate(texts, num_frames) -> list[MotionClip]``.

``ghost-jax eval text2motion`` (``ghost_jax.cli.text_eval``) takes a generator loader
``load_generator(run_dir, spec, fps)``; ``load_generator`` here is that loader for runs of
``ghost-jax train text2motion``: each text becomes one kinematic clip at the run's control rate
(sampled latents decoded by the latent run's autoencoder, ``run.generate``), long enough for
``num_frames`` frames at the evaluator's ``fps``. Every call draws fresh keys, so repeated
texts give different samples (the protocol's multimodality).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import jax

from ghost_jax.conditioning.text2motion.data import TextEmbedder
from ghost_jax.conditioning.text2motion.run import (
    default_embedder,
    generate,
    generate_single_windows,
    load_text2motion_run,
)
from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec


def control_steps(num_frames: int, fps: float, run_fps: float) -> int:
    """Control steps at ``run_fps`` whose span (steps − 1) / run_fps covers the span
    (num_frames − 1) / fps of ``num_frames`` frames at ``fps``."""
    return math.ceil((num_frames - 1) / fps * run_fps - 1e-9) + 1


def load_generator(
    run_dir: Path, spec: RobotSpec, fps: float, embedder: TextEmbedder | None = None,
    guidance: float = 2.5, seed: int = 0, num_steps: int | None = None,
) -> Callable[[list[str], int], list[MotionClip]]:
    """``generate(texts, num_frames)`` of the text2motion run at ``run_dir`` (its EMA weights,
    classifier-free ``guidance``, ``num_steps`` DDIM steps, default the run's); ValueError
    when the run's robot is not ``spec``'s. Clips of one window are sampled in batches
    (``generate_single_windows``), longer ones text by text."""
    run = load_text2motion_run(Path(run_dir))
    robot = run.latent_config["robot"]
    if robot != spec.name:
        raise ValueError(f"{run_dir}: the run generates motion of robot {robot!r}, the "
                         f"evaluator's robot is {spec.name!r}")
    embedder = default_embedder() if embedder is None else embedder
    run_fps = float(run.latent_config["fps"])
    key = jax.random.PRNGKey(seed)

    def generate_clips(texts: list[str], num_frames: int) -> list[MotionClip]:
        nonlocal key
        steps = control_steps(num_frames, fps, run_fps)
        if steps <= run.cfg.model.window:
            key, sub = jax.random.split(key)
            return generate_single_windows(run, embedder, texts, steps, sub, guidance,
                                           num_steps)
        out = []
        for text in texts:
            key, sub = jax.random.split(key)
            made = generate(run, embedder, [text], [steps], sub, guidance, num_steps)
            out.append(made.clip)
        return out

    return generate_clips
