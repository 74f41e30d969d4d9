"""An untrained audio run directory, written without training, for tests of what reads one.

``untrained_audio_run`` writes ``config.json`` (``conditioning.audio.run.config_dict``) and one
orbax checkpoint of a freshly initialised adapter's train state (step 0), so
``load_audio_run`` and everything after it run as on a trained run: only the weights are
random (identity feature statistics).
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from ghost_jax.conditioning.audio.adapter import AudioAdapter
from ghost_jax.conditioning.audio.features import AudioFeatureConfig
from ghost_jax.conditioning.audio.run import AudioRunConfig, config_dict
from ghost_jax.conditioning.audio.train import AdapterTrainConfig, init_state, make_windows


def untrained_audio_run(run_dir: Path, latent_dim: int, latent_run: Path | str = "unused",
                        features: AudioFeatureConfig | None = None,
                        width: int = 16, layers: int = 1, heads: int = 2,
                        window_s: float = 2.0, seed: int = 0) -> Path:
    """Write an audio run of a random ``layers``-layer adapter to ``latent_dim``-d latents
    (``features`` default: 16 mel bands, no chroma)."""
    run_dir = Path(run_dir)
    features = features or AudioFeatureConfig(n_mels=16, chroma=False)
    train = AdapterTrainConfig(window_s=window_s, hop_s=1.0)
    cfg = AudioRunConfig(width=width, layers=layers, heads=heads, train=train, features=features,
                         seed=seed)
    w = round(window_s * features.fps)
    adapter = AudioAdapter(num_features=features.num_features, latent_dim=latent_dim,
                           width=width, layers=layers, heads=heads, chunk=w)
    dummy = make_windows([np.zeros((w, adapter.num_features))], [np.zeros((w, latent_dim))],
                         [0], w, w, train.pool_frames, train.center)[0]
    state = init_state(adapter, train, dummy, jax.random.PRNGKey(seed))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(config_dict(
        cfg, adapter, Path(latent_run), run_dir / "pairs", ["a"], ["b"]), indent=1))
    with ocp.CheckpointManager((run_dir / "checkpoints").resolve()) as mgr:
        mgr.save(0, args=ocp.args.StandardSave(state))
        mgr.wait_until_finished()
    return run_dir


__all__ = ["untrained_audio_run"]
