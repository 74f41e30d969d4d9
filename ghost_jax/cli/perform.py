"""The audio half of ``ghost-jax run --text ... --audio SONG --alpha A``: music as style.

``run`` (``cli.text2motion.run_text``) generates the content latents from text; with
``--audio`` an audio run's adapter turns the song into style latents, one per control step
(``conditioning.audio.style``), which a content + style student (``train student
--style-source latent``) reads in every AdaLN block with strength ``--alpha``. After the
rollout the robot's dance is scored against the song's beats (``eval.dance``: BAS, foot
sliding from the simulator's foot forces).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


class StyleFlagError(ValueError):
    """``--audio`` / ``--audio-run`` / ``--alpha`` do not go together or are out of range."""


def check_style_flags(audio: Path | None, audio_run: Path | None, alpha: float | None) -> None:
    """StyleFlagError before anything loads: α outside [0, 1] or not finite, a song without
    an audio run or the other way round."""
    if alpha is not None and not (np.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise StyleFlagError(f"--alpha {alpha}: the style strength must lie in [0, 1]")
    if (audio is None) != (audio_run is None):
        raise StyleFlagError("--audio and --audio-run go together: the song and the audio run "
                             "(ghost-jax train audio) whose adapter turns it into style latents")


def check_student_style(pf: Any, student: Path, audio: Path | None,
                        alpha: float | None) -> None:
    """StyleFlagError when style flags are given to a student without a style input."""
    if (audio is not None or alpha is not None) and pf.arch.style_dim == 0:
        flags = " and ".join(f for f, v in (("--audio", audio), ("--alpha", alpha))
                             if v is not None)
        raise StyleFlagError(f"{student}: a content-only student has no style input for "
                             f"{flags} (distil one with: train student --style-source latent)")


def song_style(audio_run: Path, audio: Path, num_steps: int, fps: float, style_dim: int) -> Any:
    """``AudioStyle`` of ``audio`` for ``num_steps`` steps, its width checked against the
    student's style input."""
    from ghost_jax.conditioning.audio.style import style_latents

    style = style_latents(audio_run, audio, num_steps, fps)
    if style.latents.shape[-1] != style_dim:
        raise StyleFlagError(f"{audio_run}: the adapter makes {style.latents.shape[-1]}-d "
                             f"latents, the student's style input is {style_dim}-d")
    return style


def set_style(runner: Any, latents: np.ndarray, alpha: float | None) -> None:
    """Give a ``MujocoRunner`` of a styled student its style latents (one per library frame)
    and strength (None: the exported one)."""
    latents = np.asarray(latents, np.float32)
    if latents.shape[0] != runner.lib.num_frames:
        raise StyleFlagError(f"{latents.shape[0]} style latents for a reference of "
                             f"{runner.lib.num_frames} frames")
    runner.style_latents = latents
    runner.alpha = alpha


def dance_line(arrays: dict[str, np.ndarray], alive: int, style: Any) -> str:
    """One line: BAS of the robot against the song and its foot sliding (``eval.dance``)."""
    from ghost_jax.eval.dance import dance_scores

    if alive < 3:
        return "dance: fewer than 3 steps before the termination, nothing to score"
    beats = style.beat_times[style.beat_times < alive / style.fps]
    if not len(beats):
        return f"dance: no music beat in the {alive / style.fps:.2f} s played, no BAS"
    s = dance_scores(arrays["body_pos"][:alive], arrays["feet_pos"][:alive], style.fps, beats,
                     arrays["foot_force"][:alive])
    slide = ("no foot on the floor" if not s["contact_share"] else
             f"foot sliding {s['slide_speed']:.3f} m/s in contact ({s['slide_ratio']:.0%} of "
             "contact steps over 0.1 m/s)")
    return (f"dance: BAS {s['bas']:.3f} ({s['music_beats']} music beats at {style.tempo:.0f} "
            f"BPM, {s['motion_beats']} motion beats, sigma 0.05 s), {slide}")


__all__ = ["StyleFlagError", "check_student_style", "check_style_flags", "dance_line",
           "set_style", "song_style"]
