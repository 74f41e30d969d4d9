"""Cosine schedule: shape of ᾱ, the iDDPM endpoints, and exact inversion of q_sample."""

from __future__ import annotations

import jax
import numpy as np

from ghost_jax.student.schedule import (
    cosine_schedule,
    predict_eps_from_x0,
    predict_x0_from_eps,
    q_sample,
    schedule_from_alphas_cumprod,
)

T = 50


def test_alphas_cumprod_decreases_in_unit_interval():
    sched = cosine_schedule(T)
    ab = np.asarray(sched.alphas_cumprod)
    assert ab.shape == (T,) and sched.num_steps == T
    assert np.all(ab > 0.0) and np.all(ab <= 1.0)
    assert np.all(np.diff(ab) < 0.0)
    betas = np.asarray(sched.betas)
    assert np.all(betas > 0.0) and betas.max() <= 0.999 + 1e-6
    # ᾱ(u) = cos²((u+s)/(1+s)·π/2): the last raw β is 1 − cos²(π/2)/ᾱ((T−1)/T) = 1, so it clips.
    np.testing.assert_allclose(betas[-1], 0.999, rtol=1e-6)
    # β_0 = 1 − ᾱ(1/T)/ᾱ(0), by hand.
    s = 0.008
    f = lambda u: np.cos((u + s) / (1 + s) * np.pi / 2) ** 2  # noqa: E731
    np.testing.assert_allclose(betas[0], 1 - f(1 / T) / f(0), rtol=1e-5)
    total = sched.sqrt_alphas_cumprod**2 + sched.sqrt_one_minus_alphas_cumprod**2
    np.testing.assert_allclose(total, 1.0, atol=1e-6)


def test_x0_and_eps_recovered_at_every_t():
    sched = cosine_schedule(T)
    key_x, key_eps = jax.random.split(jax.random.key(0))
    x0 = jax.random.normal(key_x, (T, 7))
    eps = jax.random.normal(key_eps, (T, 7))
    t = np.arange(T)  # row i is noised to timestep i
    x_t = q_sample(sched, x0, t, eps)
    x0_rec = np.asarray(predict_x0_from_eps(sched, x_t, t, eps))
    eps_rec = np.asarray(predict_eps_from_x0(sched, x_t, t, x0))
    # float32 cancellation grows the error as 1/√ᾱ_t (x0) and 1/√(1−ᾱ_t) (eps): at t = T−1
    # √ᾱ ≈ 1e-3, so the tolerance scales with it instead of being one fixed number.
    tol_x0 = 1e-6 / np.asarray(sched.sqrt_alphas_cumprod)[:, None] + 1e-6
    tol_eps = 1e-6 / np.asarray(sched.sqrt_one_minus_alphas_cumprod)[:, None] + 1e-6
    assert np.all(np.abs(x0_rec - np.asarray(x0)) <= tol_x0)
    assert np.all(np.abs(eps_rec - np.asarray(eps)) <= tol_eps)


def test_schedule_from_alphas_cumprod_by_hand():
    sched = schedule_from_alphas_cumprod(np.array([0.64, 0.36]))
    np.testing.assert_allclose(sched.betas, [0.36, 1 - 0.36 / 0.64], rtol=1e-6)
    np.testing.assert_allclose(sched.sqrt_alphas_cumprod, [0.8, 0.6], rtol=1e-6)
    # x_1 = 0.6·x0 + 0.8·eps
    x_t = q_sample(sched, np.array([[1.0, -2.0]]), np.array([1]), np.array([[0.5, 0.5]]))
    np.testing.assert_allclose(x_t, [[1.0, -0.8]], rtol=1e-6)
