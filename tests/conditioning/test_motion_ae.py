"""Motion AE: heading-invariant features, per-clip windows, overfitting, the Encoder interface.

Libraries are built directly from arrays (no MuJoCo): only the fields the features read matter.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax import math as gmath
from ghost_jax.conditioning import (
    Encoder,
    MotionAE,
    MotionAETrainConfig,
    encode_library,
    feature_slices,
    library_windows,
    motion_features,
    num_motion_features,
    train_motion_ae,
)
from ghost_jax.motion.library import MotionFrame, MotionLibrary

J, K = 5, 2  # joints, tracked bodies
F = num_motion_features(J, K)


def _library(root_pos, root_quat, lin_vel, ang_vel, joint_pos, body_pos, lengths):
    n = root_pos.shape[0]
    zeros3 = jnp.zeros((n, K, 3))
    frames = MotionFrame(
        root_pos=root_pos, root_quat=root_quat, root_lin_vel=lin_vel, root_ang_vel=ang_vel,
        joint_pos=joint_pos, joint_vel=jnp.zeros_like(joint_pos), body_pos=body_pos,
        body_quat=jnp.tile(jnp.array([1.0, 0, 0, 0]), (n, K, 1)), body_lin_vel=zeros3,
        body_ang_vel=zeros3)
    lengths = np.asarray(lengths, np.int32)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int32)
    c = len(lengths)
    return MotionLibrary(frames=frames, clip_start=jnp.asarray(starts),
                         clip_length=jnp.asarray(lengths), fps=50.0,
                         clip_names=tuple(f"c{i}" for i in range(c)), clip_texts=("",) * c,
                         clip_sources=("test",) * c, tracked_bodies=("a", "b"))


def _random_library(seed: int, lengths) -> MotionLibrary:
    n = int(sum(lengths))
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    arrays = (rng.normal(size=(n, 3)), quat, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
              rng.normal(size=(n, J)), rng.normal(size=(n, K, 3)))
    return _library(*(jnp.asarray(a, jnp.float32) for a in arrays), lengths)


def _smooth_library(lengths=(24, 24, 24)) -> MotionLibrary:
    """Clips of sinusoidal joints, a turning, swaying root and bodies that follow it."""
    parts = []
    for c, length in enumerate(lengths):
        t = np.arange(length) / 50.0
        w = 2.0 + c
        yaw, tilt = 0.5 * c + 0.8 * t, 0.1 * np.sin(w * t)
        half = np.stack([yaw, tilt], 1) / 2
        q_yaw = np.stack([np.cos(half[:, 0]), 0 * t, 0 * t, np.sin(half[:, 0])], 1)
        q_tilt = np.stack([np.cos(half[:, 1]), np.sin(half[:, 1]), 0 * t, 0 * t], 1)
        quat = np.asarray(gmath.quat_mul(jnp.asarray(q_yaw), jnp.asarray(q_tilt)))
        pos = np.stack([0.5 * t, 0.1 * np.sin(w * t), 0.75 + 0.02 * np.cos(w * t)], 1)
        joints = np.stack([np.sin(w * t + j) * (0.2 + 0.1 * j) for j in range(J)], 1)
        body = pos[:, None] + np.stack([joints[:, :3], joints[:, 2:5] + 0.3], 1)
        parts.append(dict(pos=pos, quat=quat, joints=joints, body=body,
                          lin=np.gradient(pos, 0.02, axis=0),
                          ang=np.stack([w * 0.1 * np.cos(w * t), 0 * t, 0.8 + 0 * t], 1)))
    cat = {k: jnp.asarray(np.concatenate([p[k] for p in parts]), jnp.float32) for k in parts[0]}
    return _library(cat["pos"], cat["quat"], cat["lin"], cat["ang"], cat["joints"], cat["body"],
                    lengths)


def test_features_are_heading_and_position_invariant():
    lib = _random_library(0, (7, 5))
    feats = motion_features(lib)
    assert feats.shape == (12, F)
    assert sum(s.stop - s.start for s in feature_slices(J, K).values()) == F
    # Turn the whole world about z by 1.1 rad and shift it: nothing in the features changes.
    half = 0.55
    q = jnp.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    shift = jnp.array([3.0, -2.0, 0.0])
    f = lib.frames
    turned = lib.replace(frames=f.replace(
        root_pos=gmath.rotate(f.root_pos, q) + shift,
        root_quat=gmath.quat_mul(jnp.broadcast_to(q, f.root_quat.shape), f.root_quat),
        root_lin_vel=gmath.rotate(f.root_lin_vel, q), root_ang_vel=gmath.rotate(f.root_ang_vel, q),
        body_pos=gmath.rotate(f.body_pos, q) + shift))
    np.testing.assert_allclose(motion_features(turned), feats, atol=1e-5)
    # Root height and joint angles pass through unchanged.
    sl = feature_slices(J, K)
    np.testing.assert_allclose(feats[:, sl["root_height"]], f.root_pos[:, 2:3])
    np.testing.assert_allclose(feats[:, sl["joint_pos"]], f.joint_pos)


def test_windows_stay_inside_their_clip():
    lib = _random_library(1, (5, 3))
    frame_id = jnp.arange(8, dtype=jnp.float32)[:, None]  # feature = global frame index
    win = np.asarray(library_windows(lib, 4, frame_id))[..., 0]
    assert win.shape == (8, 4)
    np.testing.assert_array_equal(win[0], [0, 1, 2, 3])
    np.testing.assert_array_equal(win[3], [3, 4, 4, 4])  # clip 0 ends at frame 4: edge repeat
    np.testing.assert_array_equal(win[5], [5, 6, 7, 7])  # clip 1 starts fresh at frame 5
    np.testing.assert_array_equal(win[7], [7, 7, 7, 7])
    clip_of = np.array([0] * 5 + [1] * 3)
    assert np.all(clip_of[win.astype(int)] == clip_of[:, None])


@pytest.fixture(scope="module")
def trained():
    lib = _smooth_library()
    windows = library_windows(lib, 8)
    ae = MotionAE(num_features=F, window=8, latent_dim=16, hidden=(64, 64))
    cfg = MotionAETrainConfig(steps=200, batch_size=256, learning_rate=3e-3)
    params, losses = train_motion_ae(jax.random.key(0), ae, windows, cfg)
    return lib, windows, ae, params, losses


def test_overfits_tiny_dataset(trained):
    _, windows, ae, params, losses = trained
    assert windows.shape == (72, 8, F)
    assert losses["recon"].shape == (200,)

    def recon_mse(p):  # deterministic (posterior-mean) reconstruction, standardised units
        x = params.stats.standardize(windows)
        return float(jnp.mean((params.stats.standardize(ae.reconstruct(p, windows)) - x) ** 2))

    fresh = ae.init(jax.random.key(0)).replace(stats=params.stats)
    before, after = recon_mse(fresh), recon_mse(params)
    assert after < 0.1 * before, (before, after)
    assert float(losses["recon"][-20:].mean()) < 0.1 * float(losses["recon"][0])


def test_encoder_interface_and_preview(trained):
    lib, windows, ae, params, _ = trained
    assert isinstance(ae, Encoder) and ae.latent_dim == 16 and ae.name == "motion_ae"
    clip = 1
    start, length = int(lib.clip_start[clip]), int(lib.clip_length[clip])
    x = motion_features(lib)[start:start + length]
    z = jax.jit(ae.encode)(params, x)
    assert z.shape == (length, 16)
    np.testing.assert_allclose(z, ae.encode_windows(params, windows[start:start + length]),
                               atol=1e-5)
    np.testing.assert_allclose(encode_library(ae, params, lib)[start:start + length], z,
                               atol=1e-5)
    preview = ae.preview(params, z[3])
    assert preview.shape == (8, F)
    # The preview is in feature units: close to the window it came from, relative to the
    # spread of each feature.
    err = (preview - windows[start + 3]) / params.stats.std
    assert float(jnp.sqrt(jnp.mean(err**2))) < 0.5
