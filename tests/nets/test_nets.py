"""MLP, MoE, ΔMoE and the actor-critic interface: shapes, fusion algebra, config round-trip.

Compilation dominates on CPU, so modules are initialised once per module (fixtures), each test
jits one function, and keys use the ``unsafe_rbg`` PRNG (its init graphs compile ~2x faster
than threefry's; parameter values differ, structure does not).
"""

from __future__ import annotations

import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.nets import (
    MLP,
    ConditionGroup,
    DeltaMoE,
    NetworkConfig,
    act,
    config_from_dict,
    config_to_dict,
    delta_fuse,
    entropy,
    expert_input_ranges,
    gaussian_kl,
    log_prob,
    make_actor,
    make_actor_critic,
    sample_action,
)

KEY = jax.random.key(0, impl="unsafe_rbg")
# obs = [base 0:3 | c1 3:5 | base 5:6 | c2 6:9 | c3 9:10], width 10
GROUPS = (((3, 5),), ((6, 9),), ((9, 10),))


def _obs(*shape: int, width: int = 10) -> jax.Array:
    return jax.random.normal(jax.random.key(1), (*shape, width))


def _init(module, *args):
    return jax.jit(module.init)(KEY, *args)


def _config(kind: str) -> NetworkConfig:
    groups = tuple(ConditionGroup(f"c{i + 1}", g) for i, g in enumerate(GROUPS))
    return NetworkConfig(kind=kind, actor_hidden=(8,), critic_hidden=(6,), num_experts=3,
                         condition_groups=groups if kind == "dmoe" else (), init_log_std=-1.0,
                         actor_out_gain=1.0)


@pytest.fixture(scope="module")
def nets():
    """``kind -> (ActorCritic, params, outputs)`` for the three actor kinds.

    Obs width 10, critic obs 12, A = 4; ``outputs = ((mean, extras), value, act(...))`` on 6
    observations. One jit for init and one for apply cover all kinds (compilation dominates).
    """
    built = {kind: make_actor_critic(_config(kind), obs_size=10, critic_obs_size=12,
                                     action_size=4) for kind in ("mlp", "moe", "dmoe")}
    params = jax.jit(lambda key: {kind: net.init(key) for kind, net in built.items()})(KEY)

    @jax.jit
    def run(params, obs, critic_obs):
        return {
            kind: (net.actor_apply(params[kind], obs), net.critic_apply(params[kind], critic_obs),
                   act(net, params[kind], KEY, obs))
            for kind, net in built.items()
        }

    outputs = run(params, _obs(6), _obs(6, width=12))
    return {kind: (built[kind], params[kind], outputs[kind]) for kind in built}


def test_mlp__shapes_activation_and_layer_norm():
    mlp = MLP((8, 4), out_size=3, activation="swish", init_scheme="lecun", layer_norm=True)
    params = _init(mlp, _obs(1))
    assert "norm_0" in params["params"] and "out" in params["params"]
    out_2d, out_3d = jax.jit(lambda p: (mlp.apply(p, _obs(6)), mlp.apply(p, _obs(2, 5))))(params)
    assert out_2d.shape == (6, 3) and out_3d.shape == (2, 5, 3)
    with pytest.raises(ValueError, match="activation"):
        MLP((4,), activation="nope").init(KEY, _obs(1))


def test_moe__gate_probs_sum_to_one_and_mean_is_mixture(nets):
    net, params, _ = nets["moe"]
    moe = make_actor(net.config, net.action_size)
    experts = params["actor"]["experts"]
    assert experts["out"]["kernel"].shape == (3, 8, 4)  # stacked on a leading expert axis
    one = MLP((8,), 4)

    @jax.jit
    def run(params, obs):
        mean, probs = moe.apply({"params": params["actor"]}, obs)
        each = jax.vmap(lambda p: one.apply({"params": p}, obs))(experts)  # (3, 7, 4)
        return mean, probs, jnp.einsum("bn,nba->ba", probs, each)

    mean, probs, expected = run(params, _obs(7))
    assert mean.shape == (7, 4) and probs.shape == (7, 3)
    np.testing.assert_allclose(probs.sum(-1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(mean, expected, rtol=1e-5, atol=1e-7)  # a = Σ p_i a_i


def test_expert_input_ranges__nested_subspaces():
    ranges = expert_input_ranges(10, GROUPS)
    assert ranges == (
        ((0, 3), (5, 6)),  # expert 1: base only
        ((0, 6),),  # + c1 (3:5), merged with the base around it
        ((0, 9),),
        ((0, 10),),  # the last expert sees everything
    )
    with pytest.raises(ValueError, match="overlap"):
        expert_input_ranges(10, (((0, 4),), ((3, 5),)))
    with pytest.raises(ValueError, match="base"):
        expert_input_ranges(4, (((0, 4),),))
    with pytest.raises(ValueError, match="exceeds"):
        expert_input_ranges(4, (((2, 6),),))


def test_dmoe__expert_input_widths_differ(nets):
    _, params, _ = nets["dmoe"]
    p = params["actor"]
    widths = [p[f"experts_{i}"]["hidden_0"]["kernel"].shape[0] for i in range(4)]
    assert widths == [4, 6, 9, 10]


def test_dmoe__unit_weights_give_last_expert_and_learned_weights_near_one(nets):
    net, params, _ = nets["dmoe"]
    module = make_actor(net.config, net.action_size)
    variables = {"params": params["actor"]}

    @jax.jit
    def run(variables, obs):
        experts = module.apply(variables, obs, method=DeltaMoE.expert_actions)  # (5, 4, 4)
        fused_unit, _ = module.apply(variables, obs, weights=jnp.ones(4))
        _, learned_w = module.apply(variables, obs[None])  # extra leading axis: (1, 5, 4)
        return experts, fused_unit, learned_w

    experts, fused_unit, learned_w = run(variables, _obs(5))
    np.testing.assert_allclose(fused_unit, experts[:, -1], rtol=1e-5, atol=1e-6)
    assert learned_w.shape == (1, 5, 4)
    np.testing.assert_allclose(learned_w, 1.0, atol=0.1)  # gate output gain 0.01
    assert bool(jnp.all((learned_w > 0) & (learned_w < 2)))


def test_dmoe__two_experts_is_classifier_free_guidance():
    dmoe = DeltaMoE(groups=(((3, 10),),), hidden=(8,), out_size=2, out_gain=1.0,
                    fusion="constant")
    params = _init(dmoe, _obs(1))
    w2s = jnp.array([0.0, 0.5, 2.5])

    @jax.jit
    def run(params, obs):
        experts = dmoe.apply(params, obs, method=DeltaMoE.expert_actions)
        fused = jax.vmap(lambda w2: dmoe.apply(params, obs, weights=jnp.stack([1.0, w2]))[0])(w2s)
        shifted = dmoe.apply(params, obs.at[:, 3:].add(10.0), method=DeltaMoE.expert_actions)
        return experts, fused, shifted, dmoe.apply(params, obs)[1]

    experts, fused, shifted, learned_w = run(params, _obs(5))
    np.testing.assert_allclose(learned_w, 1.0)  # constant fusion: w = 1 + tanh(0)
    a_uncond, a_cond = experts[:, 0], experts[:, 1]
    for i, w2 in enumerate(w2s):
        np.testing.assert_allclose(fused[i], a_uncond + w2 * (a_cond - a_uncond), rtol=1e-5,
                                   atol=1e-6)
    # the unconditional expert ignores the condition group; the conditional one does not
    np.testing.assert_allclose(shifted[:, 0], a_uncond, rtol=1e-6)
    assert not np.allclose(shifted[:, 1], a_cond)


def test_delta_fuse__hand_example():
    a = jnp.array([[1.0], [3.0], [4.0]])  # three experts, A = 1
    w = jnp.array([2.0, 0.5, 3.0])
    # 2·1 + 0.5·(3 − 1) + 3·(4 − 3) = 2 + 1 + 3 = 6
    np.testing.assert_allclose(delta_fuse(a, w), [6.0])


@pytest.mark.parametrize("kind", ["mlp", "moe", "dmoe"])
def test_actor_critic__shapes_and_jit(nets, kind: str):
    _, params, ((mean, extras), value, out) = nets[kind]
    assert set(params) == {"actor", "critic", "log_std"}
    np.testing.assert_allclose(params["log_std"], -np.ones(4))
    assert mean.shape == (6, 4) and value.shape == (6,)
    assert out.action.shape == (6, 4) and out.log_prob.shape == (6,)
    np.testing.assert_allclose(out.mean, mean, rtol=1e-6)
    np.testing.assert_allclose(out.log_std, -np.ones((6, 4)))
    expected_extras = {"mlp": set(), "moe": {"gate_probs"}, "dmoe": {"fusion_weights"}}[kind]
    assert set(extras) == expected_extras
    for v in extras.values():
        assert v.shape == (6, {"moe": 3, "dmoe": 4}[kind])  # dmoe: 3 groups + 1


def test_config__json_round_trip():
    cfg = NetworkConfig(kind="dmoe", actor_hidden=(16, 8), gate_hidden=(4,),
                        condition_groups=(ConditionGroup("reference", (3, 5)),
                                          ConditionGroup("privileged", ((6, 9), (9, 10)))))
    text = json.dumps(config_to_dict(cfg))
    assert config_from_dict(json.loads(text)) == cfg
    with pytest.raises(ValueError, match="condition group"):
        NetworkConfig(kind="dmoe")
    with pytest.raises(ValueError, match="exceeds"):
        make_actor_critic(cfg, obs_size=8, critic_obs_size=4, action_size=2)


def test_gaussian_helpers__match_closed_forms():
    mean = jnp.array([[0.0, 1.0]])
    log_std = jnp.array([0.0, math.log(2.0)])
    action = jnp.array([[1.0, 3.0]])
    # dim 0: log N(1; 0, 1) = −½ − ½log2π; dim 1: z = (3 − 1)/2 = 1 → −½ − log 2 − ½log2π
    expected = -1.0 - math.log(2.0) - math.log(2 * math.pi)
    np.testing.assert_allclose(log_prob(mean, log_std, action), [expected], rtol=1e-6)
    # H = Σ ½log(2πe) + log σ = log(2πe) + log 2
    np.testing.assert_allclose(entropy(log_std), math.log(2 * math.pi * math.e) + math.log(2.0),
                               rtol=1e-6)
    # KL(N(0, 1) ‖ N(1, 2²)) = log 2 + (1 + 1)/(2·4) − ½
    kl = gaussian_kl(jnp.zeros(1), jnp.zeros(1), jnp.ones(1), jnp.array([math.log(2.0)]))
    np.testing.assert_allclose(kl, math.log(2.0) + 0.25 - 0.5, rtol=1e-6)
    samples = jax.jit(functools.partial(sample_action, KEY))(jnp.zeros((20000, 2)), log_std)
    np.testing.assert_allclose(samples.std(0), [1.0, 2.0], rtol=0.03)
