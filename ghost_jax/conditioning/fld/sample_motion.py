"""Reference motion from sampled FLD latent parameters: θ -> clips that load like any other.

A draw θ = (f, a, b) (3C,) with a phase φ₀ (C,) is a latent trajectory under FLD's dynamics:
step i has θ and phase φ₀ + f·dt·i. Each step's parameterised latent is decoded to its window
and the window's middle frame kept (the frame the centred phase refers to; index H // 2),
giving (T, D) FLD features, de-standardised. The clip is rebuilt from them
(``features_to_motion``):

* joint angles read directly, clipped to the robot's joint range;
* roll and pitch from gravity in the base frame; yaw integrated (trapezoidal) from the
  world-z angular velocity, starting at 0;
* the horizontal position integrated from the base-frame velocity turned to the world,
  starting at the origin;
* the root height, which FLD's state leaves out, from the retargeting's ground pass
  (``motion.retarget.ground_shift``): the lowest contacting foot on the floor, no foot or body
  point under it.

Phases: the channels' relative phases are part of a motion, so each draw takes the phases of
the dataset window whose θ is nearest (standardised by the dataset std) where the run's
``theta.npz`` holds them, else 0. Frequencies and amplitudes below 0 (a uniform or widened
GMM draw can give them) are clipped to 0.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from ghost_jax.conditioning.fld.features import fld_feature_slices
from ghost_jax.conditioning.fld.model import PAE, PeriodicParams, advance
from ghost_jax.conditioning.fld.samplers import (
    GMMSampler,
    OfflineSampler,
    SamplerError,
    UniformSampler,
)
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.kinematics import rotation_to_wxyz
from ghost_jax.motion.retarget import RetargetConfig, foot_contacts, ground_points, ground_shift
from ghost_jax.motion.validate import checked_clip
from ghost_jax.robots.spec import FREE_JOINT_QPOS, RobotSpec

SAMPLERS = ("offline", "uniform", "gmm")


def split_theta(theta: jax.Array, phase: jax.Array) -> PeriodicParams:
    """θ (..., 3C) and phase (..., C) -> ``PeriodicParams``."""
    f, a, b = jnp.split(jnp.asarray(theta), 3, axis=-1)
    return PeriodicParams(f, a, b, jnp.asarray(phase))


def decode_features(model: PAE, params: FLDParams, theta: jax.Array, phase: jax.Array,
                    frames: int) -> jax.Array:
    """(n, T, D) raw FLD features of ``n`` latent trajectories (θ (n, 3C), phase (n, C))."""
    p = split_theta(theta, phase)
    windows = jax.jit(model.decode)(params.net, advance(p, jnp.arange(frames), model.dt))
    mid = windows[..., model.window // 2, :]  # (T, n, D)
    return params.stats.destandardize(jnp.swapaxes(mid, 0, 1))


def features_to_motion(features: np.ndarray, spec: RobotSpec, fps: float, name: str,
                       source: str) -> MotionClip:
    """A clip from FLD features (T, 9 + J) (module docstring)."""
    s = fld_feature_slices(spec.num_joints)
    x = np.asarray(features, np.float64)
    if x.ndim != 2 or x.shape[1] != 9 + spec.num_joints or not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: FLD features must be finite (T, {9 + spec.num_joints}), got "
                         f"shape {x.shape}")
    g = x[:, s["gravity"]] / np.maximum(np.linalg.norm(x[:, s["gravity"]], axis=-1,
                                                       keepdims=True), 1e-9)
    # g = R^T (0, 0, -1) with R = Rz(yaw) Ry(pitch) Rx(roll): (sin p, -sin r cos p, -cos r cos p)
    pitch = np.arcsin(np.clip(g[:, 0], -1.0, 1.0))
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    tilt = Rotation.from_euler("ZYX", np.stack([np.zeros_like(roll), pitch, roll], -1))
    dt = 1.0 / fps
    yaw_rate = tilt.apply(x[:, s["root_ang_vel"]])[:, 2]  # Rz leaves the z component alone
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    rot = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], -1))
    vel = rot.apply(x[:, s["root_lin_vel"]])[:, :2]
    xy = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    joints = np.clip(x[:, s["joint_pos"]], spec.joint_range[:, 0], spec.joint_range[:, 1])
    quat = rotation_to_wxyz(rot)
    qpos = np.concatenate([xy, np.full((len(x), 1), spec.default_qpos[2]), quat, joints], -1)
    model = spec.mj_model()
    ground = ground_points(spec, model, qpos)
    contact = foot_contacts(ground.feet, ground.feet_xy, fps, RetargetConfig())
    qpos[:, 2] += ground_shift(ground.feet, contact, ground.body)
    return checked_clip(name=name, source=source, fps=fps, root_pos=qpos[:, :3],
                        root_quat=qpos[:, 3:7], joint_pos=qpos[:, FREE_JOINT_QPOS:],
                        num_joints=spec.num_joints, joint_names=spec.joint_names)


def nearest_phase(draws: np.ndarray, theta: dict[str, np.ndarray]) -> np.ndarray:
    """(n, C) phases of the dataset windows nearest to ``draws`` (n, 3C); zeros without them."""
    channels = draws.shape[1] // 3
    if "phase" not in theta:
        return np.zeros((draws.shape[0], channels))
    std = np.maximum(theta["std"], 1e-6)
    d2 = ((draws[:, None] - theta["theta"][None]) / std) ** 2
    return theta["phase"][np.argmin(d2.sum(-1), axis=1)]


def make_sampler(name: str, theta: np.ndarray, rng: np.random.Generator, components: int = 8,
                 widen: int = 0) -> OfflineSampler | UniformSampler | GMMSampler:
    """One of ``SAMPLERS`` over the dataset θ (M, 3C), widened ``widen`` times."""
    if name not in SAMPLERS:
        raise SamplerError(f"sampler {name!r}: expected one of {', '.join(SAMPLERS)} (ALP-GMM "
                           "needs tracking performance: it runs inside a training loop)")
    sampler = {"offline": lambda: OfflineSampler(theta),
               "uniform": lambda: UniformSampler.from_theta(theta),
               "gmm": lambda: GMMSampler.from_theta(theta, rng, components)}[name]()
    if widen and name == "offline":
        raise SamplerError("the offline sampler draws dataset θ only: it cannot be widened")
    for _ in range(widen):
        if not sampler.widen():
            raise SamplerError(f"{name} sampler: at most {sampler.expansions} expansions")
    return sampler


@dataclasses.dataclass(frozen=True)
class SampledMotion:
    """Clips decoded from sampled θ: the clips, their θ (n, 3C) and phases (n, C)."""

    clips: list[MotionClip]
    theta: np.ndarray
    phase: np.ndarray


def sample_motions(run_dir: Path, sampler: str, num: int, seconds: float, seed: int = 0,
                   components: int = 8, widen: int = 0) -> SampledMotion:
    """``num`` clips of ``seconds`` decoded from θ drawn by ``sampler`` over an FLD run's
    dataset θ (module docstring)."""
    from ghost_jax.conditioning.fld.run import load_fld_run, load_theta
    from ghost_jax.robots import load_robot

    if num < 1 or not seconds > 0:
        raise ValueError(f"need num >= 1 and seconds > 0, got {num} and {seconds}")
    model, params, config = load_fld_run(run_dir)
    data = load_theta(run_dir)
    rng = np.random.default_rng(seed)
    draws = make_sampler(sampler, data["theta"], rng, components, widen).sample(rng, num)
    c = model.channels
    draws[:, : 2 * c] = np.maximum(draws[:, : 2 * c], 0.0)  # f, a >= 0
    phase = nearest_phase(draws, data)
    fps = float(config["fps"])
    frames = max(2, round(seconds * fps))
    features = np.asarray(decode_features(model, params, draws, phase, frames))
    spec = load_robot(config["robot"])
    clips = [features_to_motion(features[i], spec, fps, f"fld_{sampler}_{i:03d}",
                                f"FLD {sampler} sample {i} of {run_dir}") for i in range(num)]
    return SampledMotion(clips, draws, phase)
