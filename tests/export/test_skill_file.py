"""Skill / HLC policy files: NumPy skill actor parity with the JAX style actor, the HLC actor,
round trip, and the errors of bad files. Tiny random networks, nothing compiled."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.obs_spec import ObsSpec, ObsTerm
from ghost_jax.export import PolicyFileError, load_policy_file
from ghost_jax.export.skill_file import (
    NumpySkillPolicy,
    build_skill_file,
    is_skill_file,
    load_skill_file,
    save_skill_file,
    with_hlc,
)
from ghost_jax.nets import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot
from ghost_jax.skills.env import SkillEnvConfig, skill_actor_spec
from ghost_jax.skills.hlc import HlcConfig
from ghost_jax.skills.policy import SkillNetworkConfig, make_skill_actor_critic, with_latent

D = 3


def _random(tree, rng, scale=0.3):
    return jax.tree.map(lambda x: scale * rng.normal(size=x.shape).astype(np.float32), tree)


def tiny_skill_file(env_cfg: TrackingConfig = TrackingConfig(), seed: int = 0, hlc: bool = False,
                    scale: float = 0.05):
    """A random-weight skill (and HLC) file of the G1 with tiny networks."""
    spec = load_robot("g1")
    rng = np.random.default_rng(seed)
    actor_spec = skill_actor_spec(env_cfg.history, spec.num_joints)
    net = SkillNetworkConfig(latent_size=D, style_hidden=(8,), actor_hidden=(16,),
                             critic_hidden=(4,), activation="elu")
    network = make_skill_actor_critic(net, actor_spec.size, 4, spec.num_joints)
    params = _random(jax.eval_shape(network.init, jax.random.PRNGKey(0)), rng, scale)
    mean = rng.normal(size=actor_spec.size).astype(np.float32) * 0.1
    std = rng.uniform(0.5, 2.0, actor_spec.size).astype(np.float32)
    sf = build_skill_file(net, params, spec, env_cfg, SkillEnvConfig(latent_size=D), actor_spec,
                          int(spec.palm_site_ids[1]), mean, std, source={"test": True})
    if not hlc:
        return sf, network, params
    hspec = ObsSpec((*actor_spec.terms, ObsTerm("command", 3)), actor_spec.history,
                    actor_spec.history_terms)
    hnet = NetworkConfig(kind="mlp", actor_hidden=(16,), critic_hidden=(4,), activation="relu")
    hnetwork = make_actor_critic(hnet, hspec.size, 4, D)
    hparams = _random(jax.eval_shape(hnetwork.init, jax.random.PRNGKey(0)), rng)
    return (with_hlc(sf, hnet, hparams, hspec, HlcConfig(llc_steps=2), np.zeros(hspec.size),
                     np.ones(hspec.size)), (network, hnetwork), (params, hparams))


def test_numpy_skill_actor_matches_jax():
    sf, network, params = tiny_skill_file()
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(5, sf.obs_size)).astype(np.float32)
    z = rng.normal(size=(5, D)).astype(np.float32)
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    normed = (obs - sf.obs_mean) / sf.obs_std
    want, _ = network.actor_apply(params, with_latent(jnp.asarray(normed), jnp.asarray(z)))
    got = sf.policy()(obs, z)
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-5, atol=1e-6)
    # one latent broadcast over a batch of observations
    np.testing.assert_allclose(sf.policy()(obs, z[0]), sf.policy()(obs, np.tile(z[0], (5, 1))),
                               rtol=1e-6)


def test_skill_and_hlc_files_round_trip(tmp_path):
    sf, (_, hnetwork), (_, hparams) = tiny_skill_file(hlc=True)
    path = save_skill_file(sf, tmp_path / "hlc.npz")
    assert is_skill_file(path)
    back = load_skill_file(path)
    assert back.kind == "hlc" and back.latent_size == D
    assert back.hand_site == sf.hand_site and "palm" in back.hand_site[1]
    assert back.hlc_config() == HlcConfig(llc_steps=2)
    assert back.skill_env_config() == SkillEnvConfig(latent_size=D)
    assert back.tracking_config() == TrackingConfig()
    rng = np.random.default_rng(2)
    x = rng.normal(size=(3, sf.obs_size + 3)).astype(np.float32)
    want, _ = hnetwork.actor_apply(hparams, jnp.asarray(x))
    np.testing.assert_allclose(back.hlc_policy()(x), np.asarray(want), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(back.policy()(x[:, :-3], np.eye(D)),
                               sf.policy()(x[:, :-3], np.eye(D)), rtol=1e-6)
    skills_only = load_skill_file(save_skill_file(tiny_skill_file()[0], tmp_path / "s.npz"))
    assert skills_only.kind == "skills"
    with pytest.raises(PolicyFileError, match="no high-level controller"):
        skills_only.hlc_policy()


def test_bad_skill_files_are_refused(tmp_path):
    sf, _, _ = tiny_skill_file()
    good = save_skill_file(sf, tmp_path / "good.npz")
    with pytest.raises(PolicyFileError, match="format"):
        load_policy_file(good)  # a tracking player refuses a skill policy
    with pytest.raises(PolicyFileError, match="no such"):
        load_skill_file(tmp_path / "missing.npz")
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")[()]))
    kernel = "params/actor/trunk/out/kernel"
    bad = dict(arrays, **{kernel: arrays[kernel][:-1]})
    meta_bad = dict(meta, arrays={**meta["arrays"], kernel: list(bad[kernel].shape)})
    np.savez(tmp_path / "bad.npz", meta=np.array(json.dumps(meta_bad)), **bad)
    with pytest.raises(PolicyFileError, match="do not form"):
        load_skill_file(tmp_path / "bad.npz")
    np.savez(tmp_path / "kind.npz", meta=np.array(json.dumps(dict(meta, kind="teacher"))),
             **arrays)
    with pytest.raises(PolicyFileError, match="kind 'teacher'"):
        load_skill_file(tmp_path / "kind.npz")
    with pytest.raises(ValueError, match="expects obs"):
        sf.policy()(np.zeros(sf.obs_size), np.zeros(D + 1))


def test_skill_network_config_is_checked():
    sf, _, _ = tiny_skill_file()
    with pytest.raises(ValueError, match="lacks"):
        NumpySkillPolicy({"latent_size": D}, sf.params, sf.obs_mean, sf.obs_std)
    bad = dict(sf.network, activation="nope")
    with pytest.raises(ValueError, match="unknown activation"):
        NumpySkillPolicy(bad, sf.params, sf.obs_mean, sf.obs_std)
    assert dataclasses.replace(sf, hlc=None).kind == "skills"
