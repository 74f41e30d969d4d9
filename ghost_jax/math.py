"""Quaternion and frame helpers for jitted code. Quaternions are **w, x, y, z**.

Single-quaternion primitives come from ``brax.math``; this module adds the batched forms and the
few frame operations the tracking task needs. Every function broadcasts over leading axes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import math as bmath

_quat_mul = jnp.vectorize(bmath.quat_mul, signature="(4),(4)->(4)")
_rotate = jnp.vectorize(bmath.rotate, signature="(3),(4)->(3)")
_inv_rotate = jnp.vectorize(bmath.inv_rotate, signature="(3),(4)->(3)")


def quat_mul(q1: jax.Array, q2: jax.Array) -> jax.Array:
    """(..., 4) Hamilton product q1 ⊗ q2."""
    return _quat_mul(q1, q2)


def quat_conj(q: jax.Array) -> jax.Array:
    """(..., 4) conjugate (the inverse of a unit quaternion)."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def rotate(v: jax.Array, q: jax.Array) -> jax.Array:
    """(..., 3) vector v rotated by q (frame of q -> world)."""
    return _rotate(v, q)


def inv_rotate(v: jax.Array, q: jax.Array) -> jax.Array:
    """(..., 3) world vector v expressed in the frame of q."""
    return _inv_rotate(v, q)


def normalize(q: jax.Array, eps: float = 1e-9) -> jax.Array:
    return q / jnp.maximum(jnp.linalg.norm(q, axis=-1, keepdims=True), eps)


def quat_angle(q: jax.Array) -> jax.Array:
    """(...) rotation angle of q in [0, π], rad (sign of q ignored)."""
    w = jnp.clip(jnp.abs(q[..., 0]), 0.0, 1.0)
    xyz = jnp.linalg.norm(q[..., 1:], axis=-1)
    return 2.0 * jnp.arctan2(xyz, w)


def quat_error_angle(q1: jax.Array, q2: jax.Array) -> jax.Array:
    """(...) angle of the rotation taking q1 to q2, rad."""
    return quat_angle(quat_mul(q2, quat_conj(q1)))


def yaw_quat(q: jax.Array) -> jax.Array:
    """(..., 4) heading-only part of q: rotation about world z by q's yaw."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    yaw = jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    zeros = jnp.zeros_like(yaw)
    return jnp.stack([jnp.cos(yaw / 2), zeros, zeros, jnp.sin(yaw / 2)], axis=-1)


def slerp(q1: jax.Array, q2: jax.Array, w: jax.Array) -> jax.Array:
    """(..., 4) spherical interpolation from q1 (w=0) to q2 (w=1), shortest arc."""
    w = jnp.asarray(w)[..., None]
    dot = jnp.sum(q1 * q2, axis=-1, keepdims=True)
    q2 = jnp.where(dot < 0, -q2, q2)
    dot = jnp.abs(dot)
    theta = jnp.arccos(jnp.clip(dot, -1.0, 1.0))
    sin_theta = jnp.sin(theta)
    near = sin_theta < 1e-6
    safe = jnp.where(near, 1.0, sin_theta)
    a = jnp.where(near, 1.0 - w, jnp.sin((1.0 - w) * theta) / safe)
    b = jnp.where(near, w, jnp.sin(w * theta) / safe)
    return normalize(a * q1 + b * q2)


def gravity_in_frame(q: jax.Array) -> jax.Array:
    """(..., 3) unit gravity direction (0, 0, -1) expressed in the frame of q."""
    g = jnp.broadcast_to(jnp.array([0.0, 0.0, -1.0], dtype=q.dtype), (*q.shape[:-1], 3))
    return inv_rotate(g, q)


def quat_to_tan_norm(q: jax.Array) -> jax.Array:
    """(..., 6) continuous 6-D rotation encoding: the first two columns of the rotation matrix."""
    x_axis = rotate(jnp.broadcast_to(jnp.array([1.0, 0.0, 0.0], q.dtype), (*q.shape[:-1], 3)), q)
    y_axis = rotate(jnp.broadcast_to(jnp.array([0.0, 1.0, 0.0], q.dtype), (*q.shape[:-1], 3)), q)
    return jnp.concatenate([x_axis, y_axis], axis=-1)
