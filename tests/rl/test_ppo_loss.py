"""PPO loss on a hand-computed 2-sample batch, value clipping, adaptive KL, and one jitted step."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.nets import ActorCritic, NetworkConfig, make_actor_critic
from ghost_jax.rl import (
    PPOBatch,
    PPOHyper,
    PPOLossConfig,
    adaptive_kl_lr,
    get_learning_rate,
    init_train_state,
    make_optimizer,
    ppo_loss,
    sgd_step,
)

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)  # 0.9189385
ENTROPY_1D = 0.5 + HALF_LOG_2PI  # ½·log(2πe) = 1.4189385 for σ = 1


def _linear_net() -> ActorCritic:
    """mean = w·obs, V = v·critic_obs[:, 0]; A = 1."""

    def actor_apply(params, obs):
        return obs * params["actor"]["w"], {}

    def critic_apply(params, critic_obs):
        return critic_obs[:, 0] * params["critic"]["v"]

    return ActorCritic(lambda key: PARAMS, actor_apply, critic_apply, NetworkConfig(), 1, 1, 1)


PARAMS = {"actor": {"w": jnp.array(0.5)}, "critic": {"v": jnp.array(1.0)},
          "log_std": jnp.zeros(1)}
NET = _linear_net()
HYPER = PPOHyper(clip_eps=0.2, value_clip_eps=0.2, value_coef=0.5, entropy_coef=0.01)


def _batch(ratios, advantages) -> PPOBatch:
    """obs [1, 2] → means [0.5, 1.0]; actions [1, 0] → new log π = [−0.125, −0.5] − ½log2π.

    The old log-probabilities are set so that π/π_old equals ``ratios``. Critic obs [0.5, 2]
    → V = [0.5, 2.0]; old values [0.0, 1.9]; returns [1, 1]. Old means [1.5, 1.0], σ_old = 1.
    """
    new_logp = jnp.array([-0.125, -0.5]) - HALF_LOG_2PI
    return PPOBatch(
        obs=jnp.array([[1.0], [2.0]]),
        critic_obs=jnp.array([[0.5], [2.0]]),
        action=jnp.array([[1.0], [0.0]]),
        log_prob=new_logp - jnp.log(jnp.asarray(ratios)),
        action_mean=jnp.array([[1.5], [1.0]]),
        action_log_std=jnp.zeros((2, 1)),
        value=jnp.array([0.0, 1.9]),
        advantage=jnp.asarray(advantages),
        ret=jnp.array([1.0, 1.0]),
    )


@pytest.mark.parametrize(
    ("ratios", "advantages", "normalize", "policy_loss", "clip_fraction"),
    [
        # advantages [3, 1] normalise to [1, −1] (mean 2, population std 1).
        # s1: min(1.5·1, 1.2·1) = 1.2; s2: min(0.7·(−1), 0.8·(−1)) = −0.8 (pessimistic clip)
        # policy loss = −(1.2 − 0.8)/2 = −0.2; both ratios are outside [0.8, 1.2]
        ([1.5, 0.7], [3.0, 1.0], True, -0.2, 1.0),
        # raw advantages [2, −1]: s1: min(1.1·2, 1.1·2) = 2.2 (inside the clip);
        # s2: min(0.5·(−1), 0.8·(−1)) = −0.8 → policy loss = −(2.2 − 0.8)/2 = −0.7
        ([1.1, 0.5], [2.0, -1.0], False, -0.7, 0.5),
    ],
)
def test_ppo_loss__hand_computed(ratios, advantages, normalize, policy_loss, clip_fraction):
    cfg = PPOLossConfig(clip_value=True, normalize_advantages=normalize)
    loss, m = jax.jit(ppo_loss, static_argnums=(2, 4))(
        PARAMS, _batch(ratios, advantages), NET, HYPER, cfg)
    # value (clipped): s1 V_clip = 0 + clip(0.5, ±0.2) = 0.2 → max(0.25, 0.64) = 0.64
    #                  s2 V_clip = 1.9 + 0.1 = 2.0     → max(1.0, 1.0)   = 1.0  → mean 0.82
    value_loss = 0.82
    np.testing.assert_allclose(m["policy_loss"], policy_loss, atol=1e-6)
    np.testing.assert_allclose(m["value_loss"], value_loss, atol=1e-6)
    np.testing.assert_allclose(m["entropy"], ENTROPY_1D, atol=1e-6)
    # loss = policy + 0.5·0.82 − 0.01·1.4189385
    np.testing.assert_allclose(loss, policy_loss + 0.5 * value_loss - 0.01 * ENTROPY_1D,
                               atol=1e-6)
    np.testing.assert_allclose(m["clip_fraction"], clip_fraction)
    # approx KL (k3) = mean(ρ − 1 − log ρ)
    expected_k3 = np.mean([r - 1 - math.log(r) for r in ratios])
    np.testing.assert_allclose(m["approx_kl"], expected_k3, rtol=1e-5)
    # exact KL(old ‖ new), σ = 1 both: s1 (1.5 − 0.5)²/2 = 0.5, s2 0 → 0.25
    np.testing.assert_allclose(m["kl"], 0.25, rtol=1e-6)


def test_ppo_loss__value_clipping_off_uses_plain_squared_error():
    cfg = PPOLossConfig(clip_value=False)
    loss, m = ppo_loss(PARAMS, _batch([1.5, 0.7], [3.0, 1.0]), NET, HYPER, cfg)
    # (0.5 − 1)² = 0.25, (2 − 1)² = 1 → 0.625; loss = −0.2 + 0.5·0.625 − 0.01·1.4189385
    np.testing.assert_allclose(m["value_loss"], 0.625, atol=1e-6)
    np.testing.assert_allclose(loss, -0.2 + 0.3125 - 0.01 * ENTROPY_1D, atol=1e-6)


def test_ppo_loss__vmaps_over_hyperparameters():
    hypers = jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v, jnp.float32) for v in x]),
                          HYPER, HYPER.replace(clip_eps=0.6))
    sweep = jax.vmap(ppo_loss, in_axes=(None, None, None, 0))
    _, m = sweep(PARAMS, _batch([1.5, 0.7], [3.0, 1.0]), NET, hypers)
    # ε = 0.6: nothing clipped → −(1.5·1 + 0.7·(−1))/2 = −0.4
    np.testing.assert_allclose(m["policy_loss"], [-0.2, -0.4], atol=1e-6)


def test_adaptive_kl_lr__rsl_rl_rule():
    target = 0.01
    lr = adaptive_kl_lr
    np.testing.assert_allclose(lr(1e-3, 0.03, target), 1e-3 / 1.5, rtol=1e-6)  # kl > 2·target
    np.testing.assert_allclose(lr(1e-3, 0.004, target), 1.5e-3, rtol=1e-6)  # kl < target/2
    np.testing.assert_allclose(lr(1e-3, 0.01, target), 1e-3, rtol=1e-6)  # in band
    np.testing.assert_allclose(lr(1e-3, 0.02, target), 1e-3, rtol=1e-6)  # 2·target: not >
    np.testing.assert_allclose(lr(9e-3, 0.0, target), 1e-2, rtol=1e-6)  # clipped to hi
    np.testing.assert_allclose(lr(1.2e-5, 1.0, target), 1e-5, rtol=1e-6)  # clipped to lo


def test_sgd_step__jits_once_and_adapts_lr():
    net = make_actor_critic(NetworkConfig(actor_hidden=(8,), critic_hidden=(8,)), 5, 6, 3)
    key_init, key_obs, key_act = jax.random.split(jax.random.key(0), 3)
    params = jax.jit(net.init)(key_init)
    hyper = PPOHyper(lr=1e-3)
    optimizer = make_optimizer(PPOLossConfig(), learning_rate=hyper.lr)
    state = init_train_state(params, optimizer, hyper)

    @jax.jit
    def on_policy_batch(params, key_obs, key_act, m=16):
        obs = jax.random.normal(key_obs, (m, 5))
        mean, _ = net.actor_apply(params, obs)
        action = mean + jax.random.normal(key_act, mean.shape)  # σ = 1
        return PPOBatch(
            obs=obs, critic_obs=jnp.ones((m, 6)), action=action,
            log_prob=jnp.sum(-0.5 * (action - mean) ** 2 - HALF_LOG_2PI, axis=-1),
            action_mean=mean, action_log_std=jnp.zeros_like(mean), value=jnp.zeros(m),
            advantage=jnp.linspace(-1.0, 1.0, m), ret=jnp.ones(m),
        )

    batch = on_policy_batch(params, key_obs, key_act)

    chex.clear_trace_counter()

    def step(state, batch, hyper):
        return sgd_step(state, batch, hyper, optimizer, net)

    step = jax.jit(chex.assert_max_traces(step, n=1))
    state, metrics = step(state, batch, hyper)
    # data collected by the current policy: KL = 0 < target/2 → lr·1.5 before the update
    np.testing.assert_allclose(metrics["kl"], 0.0, atol=1e-6)
    np.testing.assert_allclose(get_learning_rate(state.opt_state), 1.5e-3, rtol=1e-6)
    for _ in range(3):
        state, metrics = step(state, batch, hyper)
    assert int(state.step) == 4
    assert all(bool(jnp.all(jnp.isfinite(v))) for v in jax.tree.leaves(metrics))
    assert not np.allclose(state.params["log_std"], params["log_std"])
