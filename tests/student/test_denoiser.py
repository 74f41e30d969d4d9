"""adaLN denoiser: zero-init behaviour, style injection, and overfitting a tiny distillation set.

Keys use the ``unsafe_rbg`` PRNG (cheaper to compile on CPU than threefry); each test jits
one function.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.flatten_util import ravel_pytree

from ghost_jax.student.denoiser import AdaLNDenoiser, DiffusionStudent
from ghost_jax.student.losses import diffusion_loss, mlp_student_loss
from ghost_jax.student.mlp_student import MLPStudent
from ghost_jax.student.sampler import ddim_sample
from ghost_jax.student.schedule import cosine_schedule, q_sample

A, C, B = 6, 10, 32  # action width, condition width, dataset size


def _key(seed: int) -> jax.Array:
    return jax.random.key(seed, impl="unsafe_rbg")


def _normal(seed: int, *shape: int) -> jax.Array:
    return jax.random.normal(_key(seed), shape)


@pytest.fixture(scope="module")
def small():
    net = AdaLNDenoiser(action_dim=A, width=32, depth=2, freq_dim=32)
    params = jax.jit(net.init)(_key(0), _normal(1, B, A), jnp.zeros(B, jnp.int32), _normal(2, B, C))
    return net, params, jax.jit(net.apply)


def _inputs(seed: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    return (_normal(seed, B, A), jax.random.randint(_key(seed + 1), (B,), 0, 50),
            _normal(seed + 2, B, C))


def test_untrained_output_is_exactly_zero(small):
    _, params, apply = small
    for seed in (10, 20):
        np.testing.assert_array_equal(apply(params, *_inputs(seed)), 0.0)


def test_zero_adaln_makes_output_condition_independent(small):
    _, params, apply = small
    # A nonzero output layer: the blocks are still identities (gate 0) and the final adaLN is
    # LN(x), so the output is Linear(LN(Linear(x_t))), whatever t and cond are.
    out = params["params"]["final"]["out"]
    params = jax.tree.map(lambda p: p, params)
    params["params"]["final"]["out"] = {
        "kernel": _normal(5, *out["kernel"].shape), "bias": _normal(6, *out["bias"].shape)}
    x_t, t, cond = _inputs(10)
    _, t2, cond2 = _inputs(20)
    ref = apply(params, x_t, t, cond)
    assert float(jnp.abs(ref).max()) > 0.1
    np.testing.assert_array_equal(apply(params, x_t, t2, cond2), ref)
    assert not np.allclose(apply(params, x_t + 1.0, t, cond), ref)


def test_style_injection():
    net = DiffusionStudent(action_dim=A, width=16, depth=2, latent_hidden=8, latent_out=4)
    x_t, t, latent, proprio, style = (_normal(1, 2, A), jnp.array([0, 49]), _normal(2, 2, 5),
                                      _normal(3, 2, 7), _normal(4, 2, 3))

    @jax.jit
    def run(key):
        params = net.init(key, x_t, t, latent, proprio, style)
        # Perturb all weights: at init the zero modulation would hide any style effect.
        flat, unravel = ravel_pytree(params)
        params = unravel(flat + 0.3 * jax.random.normal(key, flat.shape))
        no_style = net.apply(params, x_t, t, latent, proprio)
        off = net.clone(style_strength=0.0).apply(params, x_t, t, latent, proprio, style)
        on = net.apply(params, x_t, t, latent, proprio, style)
        return params, no_style, off, on

    params, no_style, off, on = run(_key(0))
    assert {f"style_{i}" for i in range(2)} <= set(params["params"]["denoiser"])
    assert no_style.shape == (2, A)
    np.testing.assert_allclose(off, no_style, atol=1e-6)
    assert not np.allclose(on, no_style)


def _fit(loss_fn, params, steps: int, lr: float = 3e-3):
    """``steps`` Adam steps of ``loss_fn(params, key)`` in one jitted scan."""
    opt = optax.adam(lr)

    @jax.jit
    def run(params, keys):
        def step(carry, key):
            params, opt_state = carry
            loss, grads = jax.value_and_grad(loss_fn)(params, key)
            updates, opt_state = opt.update(grads, opt_state)
            return (optax.apply_updates(params, updates), opt_state), loss
        (params, _), losses = jax.lax.scan(step, (params, opt.init(params)), keys)
        return params, losses

    return run(params, jax.random.split(_key(99), steps))


def test_denoiser_overfits_tiny_dataset(small):
    net, params, _ = small
    sched = cosine_schedule(50)
    cond, actions = _normal(30, B, C), _normal(31, B, A)
    apply = net.apply
    loss = functools.partial(diffusion_loss, apply=apply, sched=sched, cond=cond,
                             action_teacher=actions)

    @jax.jit
    def evaluate(params):
        """x0-prediction MSE at every t (fixed ε) and the MSE of 2-step DDIM samples."""
        t = jnp.repeat(jnp.arange(50), B)
        cond_all, a_all = jnp.tile(cond, (50, 1)), jnp.tile(actions, (50, 1))
        x_t = q_sample(sched, a_all, t, jax.random.normal(_key(40), a_all.shape))
        mse_x0 = jnp.mean((apply(params, x_t, t, cond_all) - a_all) ** 2)
        sample = ddim_sample(lambda x, tt, c: apply(params, x, tt, c), sched, _key(41), cond,
                             actions.shape)
        return mse_x0, jnp.mean((sample - actions) ** 2)

    before = evaluate(params)
    np.testing.assert_allclose(before[0], jnp.mean(actions**2), rtol=1e-6)  # output is 0
    trained, _ = _fit(lambda p, k: loss(p, key=k), params, steps=200)
    after = evaluate(trained)
    assert after[0] < 0.1 * before[0], (before, after)
    assert after[1] < 0.1 * before[1], (before, after)


def test_mlp_student_shape_and_loss():
    net = MLPStudent(action_dim=A, hidden=(16,), latent_hidden=16, latent_out=8)
    latent, proprio = _normal(50, B, 64), _normal(51, B, 12)
    params = jax.jit(net.init)(_key(0), latent, proprio)
    assert params["params"]["latent_mlp"]["mlp"]["out"]["kernel"].shape == (16, 8)
    assert jax.jit(net.apply)(params, latent, proprio).shape == (B, A)
    # A "policy" w·x: MSE((2·(1, 2) − (1, 1))) = (1² + 3²)/2 = 5.
    loss = mlp_student_loss(2.0, lambda w, c: w * c, jnp.array([1.0, 2.0]), jnp.ones(2))
    np.testing.assert_allclose(loss, 5.0)
