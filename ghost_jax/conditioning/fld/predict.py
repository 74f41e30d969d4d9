"""Motion prediction with FLD, PAE and a non-periodic VAE baseline (the report's protocol).

A test segment is H + ``horizon`` frames of one clip. Each model reads the first H frames (the
warm-up: with H = 31 at 50 Hz, the report's 30 steps after the first frame) and predicts the
next ``horizon`` (50) frames; the errors are mean squared errors over predicted frames,
segments and the group's dimensions of

* base linear velocity (m/s, base frame), ``vel``;
* arm joint angles (rad: shoulders, elbows, wrists), ``arm``;
* leg joint angles (rad: hips, knees, ankles), ``leg``.

How each model predicts frame H - 1 + i (i = 1 .. horizon) from the warm-up window:

* **FLD / PAE**: encode the window to (f, a, b, φ), advance φ by f·dt·i (θ frozen), decode,
  take the window's last frame. The PAE is the same network trained with N = 1.
* **VAE**: the window VAE (``motion_ae.MotionAE`` over the same H-frame windows and features)
  with a **latent linear dynamics** z' = A z + c fitted by least squares on the latents of
  consecutive training windows (window t and t + 1 of one clip); z is advanced i times from the
  warm-up window's posterior mean, decoded, and the window's last frame taken. Nothing in it
  is periodic.
* **hold**: the last warm-up frame repeated (a floor every model should beat).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.conditioning.fld.features import fld_feature_slices
from ghost_jax.conditioning.fld.model import PAE
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.conditioning.motion_ae import MotionAE, MotionAEParams

ARM_WORDS = ("shoulder", "elbow", "wrist")
LEG_WORDS = ("hip", "knee", "ankle")


def joint_groups(joint_names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Indices of the arm and leg joints (by name) into the joint vector."""
    def pick(words: tuple[str, ...]) -> np.ndarray:
        return np.array([i for i, n in enumerate(joint_names) if any(w in n for w in words)])

    return {"arm": pick(ARM_WORDS), "leg": pick(LEG_WORDS)}


def segments(features: np.ndarray, clip_start: np.ndarray, clip_length: np.ndarray,
             length: int, stride: int) -> np.ndarray:
    """(S, length, D) segments of ``length`` frames every ``stride`` frames inside each clip."""
    out = [features[s + o : s + o + length] for s, n in zip(clip_start, clip_length, strict=True)
           for o in range(0, int(n) - length + 1, stride)]
    if not out:
        raise ValueError(f"no test clip has {length} frames")
    return np.stack(out)


def fld_predict(model: PAE, params: FLDParams, history: jax.Array, horizon: int) -> jax.Array:
    """History (S, H, D) raw features -> predicted frames (S, horizon, D), raw."""
    p = model.parameters(params.net, params.stats.standardize(history))
    windows = model.propagate(params.net, p, jnp.arange(1, horizon + 1))  # (N, S, H, D)
    return params.stats.destandardize(jnp.moveaxis(windows[:, :, -1], 0, 1))


def fit_latent_dynamics(z: np.ndarray, z_next: np.ndarray, ridge: float = 1e-6
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Least squares z_next ≈ z A^T + c: ``(A (L, L), c (L,))`` from pairs (M, L)."""
    x = np.concatenate([z, np.ones((len(z), 1))], axis=1)
    w = np.linalg.solve(x.T @ x + ridge * np.eye(x.shape[1]), x.T @ z_next)  # (L + 1, L)
    return w[:-1].T, w[-1]


def vae_predict(ae: MotionAE, params: MotionAEParams, dynamics: tuple[np.ndarray, np.ndarray],
                history: jax.Array, horizon: int) -> jax.Array:
    """History (S, H, D) raw -> (S, horizon, D) raw, by the VAE's latent linear dynamics."""
    a, c = (jnp.asarray(x) for x in dynamics)

    def step(z: jax.Array, _: None) -> tuple[jax.Array, jax.Array]:
        z = z @ a.T + c
        return z, ae.preview(params, z)[:, -1]

    _, frames = jax.lax.scan(step, ae.encode_windows(params, history), None, length=horizon)
    return jnp.moveaxis(frames, 0, 1)


def prediction_errors(pred: np.ndarray, target: np.ndarray, num_joints: int,
                      groups: dict[str, np.ndarray]) -> dict[str, float]:
    """MSE of base linear velocity and arm / leg joint angles, (S, N, D) each."""
    s = fld_feature_slices(num_joints)
    err = (np.asarray(pred) - np.asarray(target)) ** 2
    joints = err[..., s["joint_pos"]]
    return {"vel": float(err[..., s["root_lin_vel"]].mean()),
            "arm": float(joints[..., groups["arm"]].mean()),
            "leg": float(joints[..., groups["leg"]].mean())}
