"""The FLD latent behind the Encoder protocol, and the online fallback."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.base import Encoder
from ghost_jax.conditioning.fld.encoder import FLDEncoder, dynamics_error, fallback_update
from ghost_jax.conditioning.fld.model import PAE, PeriodicParams
from ghost_jax.conditioning.motion_ae import clip_windows

D, H, C = 5, 9, 3


def _setup():
    enc = FLDEncoder(PAE(num_features=D, window=H, channels=C, hidden=(8,), dt=0.02))
    params = enc.init(jax.random.PRNGKey(0))
    params = params.replace(theta_mean=jnp.arange(3 * C, dtype=jnp.float32),
                            theta_std=jnp.full(3 * C, 2.0))
    return enc, params


def test_encoder_shape_contract_and_layout():
    enc, params = _setup()
    assert isinstance(enc, Encoder)
    assert enc.latent_dim == 5 * C
    x = jax.random.normal(jax.random.PRNGKey(1), (20, D))
    z = jax.jit(enc.encode)(params, x)
    chex.assert_shape(z, (20, 5 * C))
    chex.assert_tree_all_finite(z)
    np.testing.assert_allclose(z[:, :C] ** 2 + z[:, C : 2 * C] ** 2, 1.0, atol=1e-5)
    p = enc.model.parameters(params.fld.net, clip_windows(x, H))
    theta = jnp.concatenate([p.f, p.a, p.b], -1)
    np.testing.assert_allclose(z[:, 2 * C :], (theta - params.theta_mean) / 2.0, rtol=1e-5,
                               atol=1e-6)
    # the phase is moved from the window's middle to its first frame: f·dt·(H-1)/2 earlier
    back = 2 * np.pi * (p.phase - p.f * 0.02 * (H - 1) / 2)
    np.testing.assert_allclose(z[:, :C], np.sin(back), atol=1e-5)
    np.testing.assert_allclose(z[:, C : 2 * C], np.cos(back), atol=1e-5)


def test_dynamics_error_formula():
    enc, params = _setup()
    k = 4
    seq = jax.random.normal(jax.random.PRNGKey(2), (H + k - 1, D))
    err, p = dynamics_error(enc.model, params.fld, seq, k)
    x = params.fld.stats.standardize(seq)
    manual = np.mean([np.mean((enc.model.propagate(params.fld.net, p, jnp.array([i]))[0]
                               - x[i : i + H]) ** 2) for i in range(k)])
    np.testing.assert_allclose(err, manual, rtol=1e-5)
    with pytest.raises(ValueError, match="H \\+ k - 1"):
        dynamics_error(enc.model, params.fld, seq[:-1], k)


def test_fallback_keeps_previous_theta_when_error_is_high():
    enc, params = _setup()
    k = 3
    seq = jax.random.normal(jax.random.PRNGKey(3), (H + k - 1, D))
    prev = PeriodicParams(f=jnp.full(C, 1.5), a=jnp.full(C, 0.3), b=jnp.zeros(C),
                          phase=jnp.full(C, 0.1))
    err, new = dynamics_error(enc.model, params.fld, seq, k)
    got, accepted, e = fallback_update(enc.model, params.fld, prev, jnp.array(5), seq, k,
                                       threshold=float(err) + 1.0)
    assert bool(accepted)
    np.testing.assert_allclose(e, err)
    for a, b in zip(got, new, strict=True):
        np.testing.assert_allclose(a, b)
    got, accepted, _ = fallback_update(enc.model, params.fld, prev, jnp.array(5), seq, k,
                                       threshold=float(err) * 0.5)
    assert not bool(accepted)
    np.testing.assert_allclose(got.f, prev.f)
    np.testing.assert_allclose(got.a, prev.a)
    np.testing.assert_allclose(got.phase, 0.1 + 1.5 * 0.02 * 5)  # advanced 5 frames
