"""Motion beats from kinematics and the beat alignment score (BAS) against music beats.

Definitions (those of Bailando, Li et al. 2022, whose evaluation code EDGE reuses):

* **Kinetic speed** of frame t: v_t = mean_k ||p_{t+1,k} - p_{t,k}|| * fps over the K keypoints
  (tracked body positions, m), i.e. the mean keypoint speed in m/s, smoothed with a Gaussian of
  std ``smooth_s`` seconds (Bailando: 5 frames at 60 fps, 1/12 s).
* **Motion (kinematic) beats**: the strict local minima of the smoothed speed (where the dancer
  momentarily stops or turns around), as times in seconds (frame index / fps). Optionally,
  minima closer than ``min_interval_s`` to a kept one are dropped (Bailando: none).
* **BAS** = (1/|B_m|) sum_{b in B_m} exp(-min_{k in B_k} (b - k)^2 / (2 sigma^2)) with B_m the
  music beats and B_k the motion beats (``over="music"``: Bailando's code averages over music
  beats), sigma in seconds (Bailando: 3 frames at 60 fps = 0.05 s). ``over="motion"`` swaps the
  roles (the formula as Bailando's paper writes it). Times in seconds make the score
  independent of the frame rate. 1 means every beat has a partner at the same instant.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

SMOOTH_S = 5.0 / 60.0  # Bailando: gaussian_filter1d(sigma=5) on 60 fps keypoints
BAS_SIGMA_S = 3.0 / 60.0  # Bailando: exp(-d^2 / 2 / 9) with d in 60 fps frames


class BeatError(ValueError):
    """Input to a beat function has the wrong shape or non-finite values."""


def kinetic_speed(positions: np.ndarray, fps: float, smooth_s: float = SMOOTH_S) -> np.ndarray:
    """(T-1,) smoothed mean keypoint speed (m/s) of ``positions (T, K, 3)`` at ``fps``.

    Entry t is the speed between frames t and t+1.
    """
    p = np.asarray(positions, np.float64)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] < 3:
        raise BeatError(f"keypoint positions must be (T >= 3, K, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BeatError("keypoint positions hold non-finite values")
    if fps <= 0:
        raise BeatError(f"fps must be > 0, got {fps}")
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1).mean(axis=-1) * fps
    sigma = smooth_s * fps
    return gaussian_filter1d(speed, sigma) if sigma > 0 else speed


def motion_beats(positions: np.ndarray, fps: float, smooth_s: float = SMOOTH_S,
                 min_interval_s: float = 0.0) -> np.ndarray:
    """(B,) times (s) of the kinematic beats of ``positions (T, K, 3)`` (module docstring)."""
    speed = kinetic_speed(positions, fps, smooth_s)
    frames = argrelextrema(speed, np.less)[0]
    times = frames / fps
    if min_interval_s > 0 and len(times):
        kept = [times[0]]
        for t in times[1:]:
            if t - kept[-1] >= min_interval_s:
                kept.append(t)
        times = np.asarray(kept)
    return times.astype(np.float64)


def beat_alignment_score(music_beats: np.ndarray, motion_beats: np.ndarray,
                         sigma_s: float = BAS_SIGMA_S,
                         over: Literal["music", "motion"] = "music") -> float:
    """BAS of beat times in seconds (module docstring); 0 when the other side has no beats.

    Args:
      music_beats: (B_m,) music beat times (s).
      motion_beats: (B_k,) motion beat times (s).
      sigma_s: the Gaussian's std (s).
      over: which beats are averaged over (each looks for its nearest partner on the other side).
    """
    music, motion = (np.asarray(b, np.float64).reshape(-1) for b in (music_beats, motion_beats))
    if sigma_s <= 0:
        raise BeatError(f"sigma_s must be > 0, got {sigma_s}")
    if not (np.all(np.isfinite(music)) and np.all(np.isfinite(motion))):
        raise BeatError("beat times hold non-finite values")
    anchors, partners = (music, motion) if over == "music" else (motion, music)
    if len(anchors) == 0:
        raise BeatError(f"no {over} beats to average over")
    if len(partners) == 0:
        return 0.0
    d2 = np.min((anchors[:, None] - partners[None, :]) ** 2, axis=1)
    return float(np.mean(np.exp(-d2 / (2.0 * sigma_s**2))))
