"""DDIM: respacing rule, a step worked by hand, exact x0 at the end, determinism, k steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from ghost_jax.student.denoiser import AdaLNDenoiser
from ghost_jax.student.sampler import ddim_sample, ddim_step, ddim_timesteps
from ghost_jax.student.schedule import cosine_schedule, schedule_from_alphas_cumprod

# ᾱ = (0.64, 0.36): √ᾱ = (0.8, 0.6), √(1−ᾱ) = (0.6, 0.8). Two steps use t = 1 then t = 0.
HAND = schedule_from_alphas_cumprod(np.array([0.64, 0.36]))
X0 = jnp.array([[0.5, -1.0]])


def test_respacing():
    assert ddim_timesteps(50, 2).tolist() == [49, 0]
    assert ddim_timesteps(50, 1).tolist() == [49]
    assert ddim_timesteps(50, 4).tolist() == [49, 33, 16, 0]  # 49, 32.67, 16.33, 0 rounded
    assert ddim_timesteps(50, 50).tolist() == list(range(49, -1, -1))
    for k in (0, 51):
        with pytest.raises(ValueError):
            ddim_timesteps(50, k)


def test_ddim_step_by_hand():
    # From x_1 = n with x0_hat = c: eps_hat = (n − 0.6c)/0.8, and
    # x_0 = 0.8c + 0.6·eps_hat = 0.8c + 0.75n − 0.45c = 0.35c + 0.75n.
    # n = (1, 2), c = (0.5, −1): x_0 = (0.175 + 0.75, −0.35 + 1.5) = (0.925, 1.15).
    x_prev = ddim_step(HAND, jnp.array([[1.0, 2.0]]), 1, X0, HAND.alphas_cumprod[0])
    np.testing.assert_allclose(x_prev, [[0.925, 1.15]], rtol=1e-6)


def test_oracle_sample_ends_exactly_at_x0():
    calls = []

    def oracle(x_t, t, cond):
        calls.append((np.asarray(x_t), np.asarray(t)))
        return jnp.broadcast_to(X0, x_t.shape)

    key = jax.random.key(3)
    out = ddim_sample(oracle, HAND, key, None, (1, 2), num_steps=2)
    np.testing.assert_array_equal(out, X0)
    n = np.asarray(jax.random.normal(key, (1, 2)))
    (x1, t1), (x0_in, t0) = calls
    np.testing.assert_array_equal(x1, n)  # x_T is the key's normal draw
    assert t1.tolist() == [1] and t0.tolist() == [0]
    np.testing.assert_allclose(x0_in, 0.35 * np.asarray(X0) + 0.75 * n, rtol=1e-5)


def test_eta_and_clip():
    sched = cosine_schedule(10)
    model = lambda x, t, c: 3.0 * x + c  # noqa: E731
    cond = jnp.ones((4, 3))
    out = ddim_sample(model, sched, jax.random.key(0), cond, (4, 3), num_steps=3, clip_x0=1.0)
    assert float(jnp.abs(out).max()) <= 1.0
    a = ddim_sample(model, sched, jax.random.key(0), cond, (4, 3), num_steps=3, eta=1.0)
    b = ddim_sample(model, sched, jax.random.key(0), cond, (4, 3), num_steps=3)
    assert not np.allclose(a, b)


@pytest.fixture(scope="module")
def denoiser():
    """A small AdaLNDenoiser with every weight perturbed, so its output depends on x_t, t, cond."""
    net = AdaLNDenoiser(action_dim=5, width=16, depth=1, freq_dim=16)
    cond = jax.random.normal(jax.random.key(1), (3, 6))

    @jax.jit
    def init(key):
        params = net.init(key, jnp.zeros((3, 5)), jnp.zeros(3, jnp.int32), cond)
        flat, unravel = ravel_pytree(params)
        return unravel(flat + 0.1 * jax.random.normal(jax.random.fold_in(key, 1), flat.shape))

    return net, init(jax.random.key(2)), cond


@pytest.mark.parametrize("k", [1, 2, 4])
def test_denoiser_sample_shapes_and_determinism(denoiser, k):
    net, params, cond = denoiser
    sched = cosine_schedule(50)
    sample = jax.jit(lambda key: ddim_sample(
        lambda x, t, c: net.apply(params, x, t, c), sched, key, cond, (3, 5), num_steps=k))
    a, b, c = sample(jax.random.key(7)), sample(jax.random.key(7)), sample(jax.random.key(8))
    assert a.shape == (3, 5) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
