"""GAE: hand-computed 3-step examples for terminations, time-outs and CaT soft dones."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ghost_jax.rl import compute_gae

GAMMA, LAM = 0.9, 0.8  # γλ = 0.72
R = [1.0, 2.0, 3.0]
V = [0.5, 1.0, 1.5]
V_NEXT = [1.0, 1.5, 2.0]
gae = jax.jit(compute_gae)


def _col(x) -> jax.Array:
    return jnp.asarray(x, jnp.float32)[:, None]


def _run(term=(0, 0, 0), soft=(0, 0, 0), trunc=(0, 0, 0), gamma=GAMMA, lam=LAM):
    """Single env: arrays (T=3, B=1)."""
    adv, ret = gae(_col(R), _col(V), _col(V_NEXT), _col(term), _col(soft), _col(trunc), gamma,
                   lam)
    return np.asarray(adv[:, 0]), np.asarray(ret[:, 0])


def test_gae__no_dones_hand_example():
    # δ0 = 1 + 0.9·1.0 − 0.5 = 1.4
    # δ1 = 2 + 0.9·1.5 − 1.0 = 2.35
    # δ2 = 3 + 0.9·2.0 − 1.5 = 3.3
    # A2 = 3.3; A1 = 2.35 + 0.72·3.3 = 4.726; A0 = 1.4 + 0.72·4.726 = 4.80272
    adv, ret = _run()
    np.testing.assert_allclose(adv, [4.80272, 4.726, 3.3], rtol=1e-6)
    np.testing.assert_allclose(ret, [5.30272, 5.726, 4.8], rtol=1e-6)  # A + V


def test_gae__termination_stops_bootstrap_and_trace():
    # term at t=1: δ1 = 2 + 0 − 1.0 = 1.0; A1 = δ1 (trace cut); A0 = 1.4 + 0.72·1.0 = 2.12
    adv, _ = _run(term=(0, 1, 0))
    np.testing.assert_allclose(adv, [2.12, 1.0, 3.3], rtol=1e-6)


def test_gae__truncation_bootstraps_but_cuts_trace():
    # trunc at t=1: δ1 = 2.35 (bootstraps on V(true next obs) = 1.5) but A1 = δ1 = 2.35;
    # A0 = 1.4 + 0.72·2.35 = 3.092
    adv, _ = _run(trunc=(0, 1, 0))
    np.testing.assert_allclose(adv, [3.092, 2.35, 3.3], rtol=1e-6)


def test_gae__soft_done_half_halves_bootstrap_and_trace():
    # soft δ = 0.5 at t=1: δ1 = 2 + 0.9·0.5·1.5 − 1.0 = 1.675
    # A1 = 1.675 + 0.72·0.5·3.3 = 2.863; A0 = 1.4 + 0.72·2.863 = 3.46136
    adv, _ = _run(soft=(0, 0.5, 0))
    np.testing.assert_allclose(adv, [3.46136, 2.863, 3.3], rtol=1e-6)
    # soft δ = 1 behaves like a termination
    np.testing.assert_allclose(_run(soft=(0, 1, 0))[0], _run(term=(0, 1, 0))[0], rtol=1e-6)


def test_gae__batched_matches_python_loop_and_vmaps_over_gamma():
    t, b = 7, 4
    k = jax.random.split(jax.random.key(0), 6)
    r, v, vn = (jax.random.normal(k[i], (t, b)) for i in range(3))
    term = (jax.random.uniform(k[3], (t, b)) < 0.2).astype(jnp.float32)
    trunc = (jax.random.uniform(k[4], (t, b)) < 0.2).astype(jnp.float32)
    soft = jax.random.uniform(k[5], (t, b)) * 0.3
    adv, ret = gae(r, v, vn, term, soft, trunc, 0.99, 0.95)
    assert adv.shape == ret.shape == (t, b)

    r_, v_, vn_, te, tr, so = (np.asarray(x, np.float64) for x in (r, v, vn, term, trunc, soft))
    expected = np.zeros((t, b))
    nxt = np.zeros(b)
    for i in reversed(range(t)):
        delta = r_[i] + 0.99 * (1 - te[i]) * (1 - so[i]) * vn_[i] - v_[i]
        nxt = delta + 0.99 * 0.95 * (1 - np.maximum(te[i], tr[i])) * (1 - so[i]) * nxt
        expected[i] = nxt
    np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)

    sweep = jax.jit(jax.vmap(compute_gae, in_axes=(None,) * 6 + (0, None)))
    adv_sweep, _ = sweep(r, v, vn, term, soft, trunc, jnp.array([0.99, 0.5]), 0.95)
    np.testing.assert_allclose(adv_sweep[0], adv, rtol=1e-6)
