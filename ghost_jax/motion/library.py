"""MotionLibrary: all clips as one pytree of concatenated frames, sampled under jit.

``build_library`` runs once, offline: it resamples every clip to the control rate, differentiates
velocities and runs MuJoCo forward kinematics for the tracked bodies. The result is a
``flax.struct`` pytree of device arrays (N = total frames over C clips, K = tracked bodies) with
per-clip offsets and lengths, so ``frame_at(lib, clip, t)`` is a gather plus an interpolation.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.motion.clip import MotionClip, MotionFormatError
from ghost_jax.motion.kinematics import clip_kinematics, resample
from ghost_jax.robots.spec import RobotSpec

DEFAULT_FPS = 50.0
MIN_FRAMES = 2
# A clip is over once the playback time reaches its duration less this (s): the rule of the MJX
# env, the MuJoCo runner and ``MotionLibrary.clip_control_steps``. Above float32's rounding of
# ``start + k * control_dt`` (about 1e-5 s at a minute) and far below a control step.
CLIP_END_TOL = 1e-4
# ``frame_at`` holds the last pose at rest from this many frames past a clip's last frame (a
# margin over float32 rounding, so the last frame itself keeps its velocities).
HELD_TOL_FRAMES = 0.01


@struct.dataclass
class MotionFrame:
    """The reference at one instant (leading batch axes allowed). World frame unless noted.

    root_pos (3,), root_quat (4,) wxyz, root_lin_vel (3,), root_ang_vel (3,),
    joint_pos (J,), joint_vel (J,), body_pos (K, 3), body_quat (K, 4),
    body_lin_vel (K, 3), body_ang_vel (K, 3) for the K tracked bodies.
    """

    root_pos: jax.Array
    root_quat: jax.Array
    root_lin_vel: jax.Array
    root_ang_vel: jax.Array
    joint_pos: jax.Array
    joint_vel: jax.Array
    body_pos: jax.Array
    body_quat: jax.Array
    body_lin_vel: jax.Array
    body_ang_vel: jax.Array


@struct.dataclass
class MotionLibrary:
    """Concatenated frames of C clips (N frames in all) at one frame rate.

    Attributes:
      frames: a MotionFrame whose arrays have a leading (N,) axis.
      clip_start: (C,) int32 index of each clip's first frame in ``frames``.
      clip_length: (C,) int32 frames per clip.
      fps: frame rate (static).
      clip_names / clip_texts / clip_sources: (C,) static metadata.
      tracked_bodies: (K,) static names of the bodies in ``body_*``.
    """

    frames: MotionFrame
    clip_start: jax.Array
    clip_length: jax.Array
    fps: float = struct.field(pytree_node=False)
    clip_names: tuple[str, ...] = struct.field(pytree_node=False)
    clip_texts: tuple[str, ...] = struct.field(pytree_node=False)
    clip_sources: tuple[str, ...] = struct.field(pytree_node=False)
    tracked_bodies: tuple[str, ...] = struct.field(pytree_node=False)

    @property
    def num_clips(self) -> int:
        return len(self.clip_names)

    @property
    def num_frames(self) -> int:
        return int(self.frames.joint_pos.shape[0])

    @property
    def dt(self) -> float:
        return 1.0 / self.fps

    def clip_duration(self, clip: jax.Array) -> jax.Array:
        """Seconds from a clip's first to last frame; broadcasts over ``clip``."""
        return (self.clip_length[clip] - 1).astype(jnp.float32) / self.fps

    @property
    def clip_categories(self) -> tuple[str, ...]:
        """(C,) each clip's category: its file's folder name (``dance``, ``karate``, ... in
        g1_moves), ``builtin`` for generated clips."""
        return tuple("builtin" if src == "builtin" else Path(src).parent.name or "."
                     for src in self.clip_sources)

    def clip_control_steps(self, control_dt: float) -> tuple[int, ...]:
        """(C,) control steps that play each clip from its first frame to its end (the env's
        clip-over rule: ``k * control_dt >= duration - CLIP_END_TOL``)."""
        durations = (np.asarray(self.clip_length, np.float64) - 1) / self.fps
        steps = np.ceil((durations - CLIP_END_TOL) / control_dt)
        return tuple(int(k) for k in np.maximum(steps, 1))

    def clip_frames(self, clip: int) -> MotionFrame:
        """All frames of one clip (host-side indexing, for evaluation and export)."""
        start, length = int(self.clip_start[clip]), int(self.clip_length[clip])
        return jax.tree.map(lambda x: x[start : start + length], self.frames)


def unique_names(names: Sequence[str]) -> tuple[str, ...]:
    """``names`` with each repeat suffixed by its occurrence (``walk``, ``walk#2``, ...), so that
    per-clip results keyed by name keep one row per clip (a clip listed twice, or two files of
    one name in different folders)."""
    used: set[str] = set()
    out = []
    for name in names:
        candidate, k = name, 1
        while candidate in used:
            k += 1
            candidate = f"{name}#{k}"
        used.add(candidate)
        out.append(candidate)
    return tuple(out)


def build_library(
    clips: Sequence[MotionClip], spec: RobotSpec, fps: float = DEFAULT_FPS
) -> MotionLibrary:
    """Resample, differentiate and run FK on every clip; concatenate into one MotionLibrary."""
    if not clips:
        raise MotionFormatError("no motion clips given: the library needs at least one")
    model = spec.mj_model()
    body_idx = spec.tracked_body_ids - 1  # FK arrays skip the world body
    parts: list[dict[str, np.ndarray]] = []
    lengths = []
    for clip in clips:
        if clip.joint_pos.shape[1] != spec.num_joints:
            raise MotionFormatError(
                f"{clip.source}: {clip.joint_pos.shape[1]} joints, robot '{spec.name}' has "
                f"{spec.num_joints}"
            )
        clip_r = resample(clip, fps)
        if clip_r.num_frames < MIN_FRAMES:
            raise MotionFormatError(
                f"{clip.source}: {clip_r.num_frames} frame(s) at {fps} fps; need {MIN_FRAMES}"
            )
        kin = clip_kinematics(spec, clip_r, model)
        parts.append(
            dict(
                root_pos=clip_r.root_pos,
                root_quat=clip_r.root_quat,
                root_lin_vel=kin.root_lin_vel,
                root_ang_vel=kin.root_ang_vel,
                joint_pos=clip_r.joint_pos,
                joint_vel=kin.joint_vel,
                body_pos=kin.body_pos[:, body_idx],
                body_quat=kin.body_quat[:, body_idx],
                body_lin_vel=kin.body_lin_vel[:, body_idx],
                body_ang_vel=kin.body_ang_vel[:, body_idx],
            )
        )
        lengths.append(clip_r.num_frames)
    stacked = {k: jnp.asarray(np.concatenate([p[k] for p in parts]), jnp.float32) for k in parts[0]}
    lengths_np = np.asarray(lengths, dtype=np.int32)
    starts = np.concatenate([[0], np.cumsum(lengths_np)[:-1]]).astype(np.int32)
    return MotionLibrary(
        frames=MotionFrame(**stacked),
        clip_start=jnp.asarray(starts),
        clip_length=jnp.asarray(lengths_np),
        fps=float(fps),
        clip_names=unique_names([c.name for c in clips]),
        clip_texts=tuple(c.text for c in clips),
        clip_sources=tuple(c.source for c in clips),
        tracked_bodies=spec.tracked_bodies,
    )


def frame_at(lib: MotionLibrary, clip: jax.Array, t: jax.Array) -> MotionFrame:
    """The reference of ``clip`` at time ``t`` seconds, interpolated between frames.

    Positions, velocities and joint angles are interpolated linearly, orientations by slerp.
    ``t`` is clamped to the clip, so the last pose holds after the clip ends, at rest: its
    velocities are zero there (a future frame the actor sees past the end, the bootstrap
    observation of a clip-end time-out). Broadcasts over matching leading shapes of ``clip``
    and ``t`` (scalars give one frame).
    """
    length = lib.clip_length[clip]
    last = (length - 1).astype(jnp.float32)
    x_raw = t * lib.fps
    moving = (x_raw <= last + HELD_TOL_FRAMES).astype(jnp.float32)
    x = jnp.clip(x_raw, 0.0, last)
    i0 = jnp.floor(x).astype(jnp.int32)
    i1 = jnp.minimum(i0 + 1, length - 1)
    w = x - i0
    g0 = lib.clip_start[clip] + i0
    g1 = lib.clip_start[clip] + i1
    f0 = jax.tree.map(lambda a: a[g0], lib.frames)
    f1 = jax.tree.map(lambda a: a[g1], lib.frames)

    def lerp(a: jax.Array, b: jax.Array) -> jax.Array:
        ww = w.reshape(w.shape + (1,) * (a.ndim - w.ndim))
        return (1.0 - ww) * a + ww * b

    def slerp(a: jax.Array, b: jax.Array) -> jax.Array:
        ww = w.reshape(w.shape + (1,) * (a.ndim - 1 - w.ndim))
        return gmath.slerp(a, b, ww)

    def vel(a: jax.Array, b: jax.Array) -> jax.Array:
        return lerp(a, b) * moving.reshape(moving.shape + (1,) * (a.ndim - moving.ndim))

    return MotionFrame(
        root_pos=lerp(f0.root_pos, f1.root_pos),
        root_quat=slerp(f0.root_quat, f1.root_quat),
        root_lin_vel=vel(f0.root_lin_vel, f1.root_lin_vel),
        root_ang_vel=vel(f0.root_ang_vel, f1.root_ang_vel),
        joint_pos=lerp(f0.joint_pos, f1.joint_pos),
        joint_vel=vel(f0.joint_vel, f1.joint_vel),
        body_pos=lerp(f0.body_pos, f1.body_pos),
        body_quat=slerp(f0.body_quat, f1.body_quat),
        body_lin_vel=vel(f0.body_lin_vel, f1.body_lin_vel),
        body_ang_vel=vel(f0.body_ang_vel, f1.body_ang_vel),
    )


def bin_edges(clip_lengths: jax.Array, num_bins: int) -> tuple[jax.Array, jax.Array]:
    """Integer frame range ``[lo, hi)`` of each of a clip's K start bins (the adaptive
    sampler's bins; the env draws start times and records failures with them).

    Args:
      clip_lengths: (...,) frames per clip.
      num_bins: K.

    Returns:
      ``(lo, hi)``, each (..., K): ``lo_k = ⌈k·L/K⌉``, ``hi_k = lo_{k+1}``.
    """
    length = jnp.asarray(clip_lengths, jnp.int32)[..., None]
    k = jnp.arange(num_bins + 1, dtype=jnp.int32)
    edges = (k * length + num_bins - 1) // num_bins  # ⌈k·L/K⌉
    return edges[..., :-1], edges[..., 1:]


def sample(lib: MotionLibrary, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniformly random clip and a uniform time inside it: (clip int32 (), t float32 () s)."""
    key_clip, key_time = jax.random.split(key)
    clip = jax.random.randint(key_clip, (), 0, lib.num_clips)
    t = jax.random.uniform(key_time, ()) * lib.clip_duration(clip)
    return clip, t


def load_clips(spec: RobotSpec, motions: Sequence[str] = (), fps: float | None = None
               ) -> list[MotionClip]:
    """Clips by built-in name (``stand``, ``squat``, ...) or motion file path, in order.

    Empty ``motions``: the built-in set. ``fps`` is the frame rate of files that carry none.
    """
    import os
    from pathlib import Path

    from ghost_jax.motion.builtin import BUILTIN_CLIPS, builtin_clips, make_builtin_clip
    from ghost_jax.motion.formats import load_motion

    if not motions:
        return builtin_clips(spec)
    return [make_builtin_clip(spec, m) if m in BUILTIN_CLIPS and not os.path.exists(m)
            else load_motion(Path(m), spec, default_fps=fps) for m in motions]

