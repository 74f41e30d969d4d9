"""Music -> the content + style student's style latents, one per control step.

An audio run's adapter (``run.py``) maps a music file's features (``features.py``, frame t at
t / fps s) to motion-space latents (T, L), one per control step at the same rate; the student
(``student.dagger``, ``style_source="latent"``) reads the latent of the current step as its
style. ``style_latents`` does that for a clip of ``num_steps`` control steps: frames 0 ..
num_steps − 1 of the music, so step t of the robot hears the music at t / fps s.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ghost_jax.conditioning.audio.features import AudioError, AudioFeatureConfig, audio_features


class AudioStyle(NamedTuple):
    """Style latents of a song and what they were made from.

    latents: (num_steps, L) float32 adapter latents, row t for control step t.
    beat_times: (B,) the music's beats (s) inside the clip (for the beat alignment score).
    tempo: librosa's tempo estimate (BPM); duration: seconds of music; fps: the step rate.
    """

    latents: np.ndarray
    beat_times: np.ndarray
    tempo: float
    duration: float
    fps: float


def style_latents(audio_run: Path, music: Path, num_steps: int, fps: float,
                  cache_dir: str | Path | None = None) -> AudioStyle:
    """The audio run's latents of ``music`` for ``num_steps`` control steps at ``fps``.

    Raises:
      AudioError: the music cannot be read or used (unreadable, silent, too short, non-finite;
        ``features.audio_features``), is shorter than the clip, or the run's features are at
        another rate than the control steps.
      FileNotFoundError: ``music`` or the audio run is missing.
    """
    from ghost_jax.conditioning.audio.run import load_audio_run

    music = Path(music)
    if not music.is_file():
        raise FileNotFoundError(f"{music}: no such music file")
    if num_steps < 1:
        raise AudioError(f"{music}: need at least one control step, got {num_steps}")
    adapter, state, config = load_audio_run(Path(audio_run))
    cfg = AudioFeatureConfig(**config["features"])
    if not np.isclose(cfg.fps, fps):
        raise AudioError(f"{audio_run}: the adapter reads features at {cfg.fps} fps, the "
                         f"student acts at {fps}")
    feats = audio_features(music, cfg, cache_dir)
    frames = feats.features.shape[0]
    if frames < num_steps:
        raise AudioError(f"{music}: {feats.duration:.2f} s of music ({frames} frames) is "
                         f"shorter than the clip's {num_steps} control steps "
                         f"({num_steps / fps:.2f} s): shorten --seconds or use a longer song")
    z = np.asarray(adapter.encode(state.params, feats.features[:num_steps]), np.float32)
    beats = feats.beat_times[feats.beat_times < num_steps / fps]
    return AudioStyle(latents=z, beat_times=beats, tempo=feats.tempo, duration=feats.duration,
                      fps=float(fps))


__all__ = ["AudioStyle", "style_latents"]
