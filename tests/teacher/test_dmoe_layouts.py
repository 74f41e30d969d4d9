"""ΔMoE condition layouts: the RoboPerform one nests proprioception ⊂ + content ⊂ + style.

On the tracking env's real actor ObsSpec (built from its config, no MJX): which indices each
named group holds, and, through the Jacobian of every expert of a ΔMoE built on them, that
expert 1 reads proprioception only, expert 2 adds the content terms and expert 3 the style
terms: the gradient is exactly zero outside and non-zero on every term inside.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.observations import PROPRIO_TERMS, actor_spec
from ghost_jax.nets.actor_critic import NetworkConfig, config_from_dict, config_to_dict, make_actor
from ghost_jax.nets.moe import DeltaMoE
from ghost_jax.teacher.train import DMOE_LAYOUTS, spec_groups

J = 29
CONTENT = ("ref_anchor_pos", "ref_anchor_ori", "ref_joint_pos")
STYLE = ("ref_joint_vel",)


def _spec(**kw):
    return actor_spec(TrackingConfig(**kw), J)


def test_perform_layout_groups_hold_content_then_style():
    spec = _spec(actor_anchor_pos=True)
    s = spec.slices()
    groups = spec_groups(spec, "perform")
    assert [g.name for g in groups] == ["content", "style"]
    assert groups[0].slices == tuple((s[n].start, s[n].stop) for n in CONTENT)
    assert groups[1].slices == ((s["ref_joint_vel"].start, s["ref_joint_vel"].stop),)
    # without the anchor position in the actor observation, content keeps the rest
    spec = _spec(actor_anchor_pos=False)
    assert "ref_anchor_pos" not in spec.slices()
    assert len(spec_groups(spec, "perform")[0].slices) == 2


def test_default_layout_is_unchanged():
    assert NetworkConfig().dmoe_layout == "reference"
    spec = _spec()
    s = spec.slices()
    names = [g.name for g in spec_groups(spec)]
    assert names == [n for n, _ in DMOE_LAYOUTS["reference"]]
    assert spec_groups(spec)[0].slices == tuple((s[n].start, s[n].stop)
                                                for n in ("ref_joint_pos", "ref_joint_vel"))


def test_bad_layout_is_refused():
    with pytest.raises(ValueError, match="unknown ΔMoE layout"):
        NetworkConfig(dmoe_layout="nested")
    with pytest.raises(ValueError, match="unknown ΔMoE layout"):
        spec_groups(_spec(), "nested")


def test_config_round_trips_the_layout():
    groups = spec_groups(_spec(), "perform")
    cfg = NetworkConfig(kind="dmoe", condition_groups=groups, dmoe_layout="perform")
    assert config_from_dict(config_to_dict(cfg)) == cfg
    old = config_to_dict(NetworkConfig())
    del old["dmoe_layout"]  # a config.json from before layouts
    assert config_from_dict(old).dmoe_layout == "reference"


def test_nested_experts_see_proprio_then_content_then_style():
    spec = _spec(actor_anchor_pos=True)
    s = spec.slices()
    cfg = NetworkConfig(kind="dmoe", actor_hidden=(16,), actor_out_gain=1.0,
                        condition_groups=spec_groups(spec, "perform"), dmoe_layout="perform")
    actor = make_actor(cfg, 3)
    obs = jax.random.normal(jax.random.PRNGKey(0), (spec.size,))
    variables = actor.init(jax.random.PRNGKey(1), obs[None])

    def experts(o):
        return actor.apply(variables, o, method=DeltaMoE.expert_actions)  # (n, A)

    jac = np.abs(np.asarray(jax.jit(jax.jacobian(experts))(obs))).sum(axis=1)  # (n, D)
    assert jac.shape == (3, spec.size)
    visible = [PROPRIO_TERMS, PROPRIO_TERMS + CONTENT, PROPRIO_TERMS + CONTENT + STYLE]
    for expert, names in enumerate(visible):
        for name, sl in s.items():
            g = jac[expert, sl]
            if name in names:
                assert g.min() > 0, (expert, name)  # every index of a seen term matters
            else:
                assert g.max() == 0, (expert, name)  # exactly blind to the rest
    # the fused action at w = 1 is the fully conditioned expert (the chain telescopes)
    mean, _ = actor.apply(variables, obs, weights=jnp.ones(3))
    np.testing.assert_allclose(np.asarray(mean), np.asarray(experts(obs))[-1], atol=1e-6)
