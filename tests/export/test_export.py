"""Policy export: NumPy actor parity with the JAX teacher policy, file round trip and validation.

Networks are built directly (``make_actor_critic`` + random parameters on an env-free
observation size), so nothing here compiles an environment.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training.acme import running_statistics

from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.export import (
    VERSION,
    PolicyFileError,
    build_policy_file,
    export_policy,
    load_policy_file,
    save_policy_file,
)
from ghost_jax.export.policy_file import flatten_params
from ghost_jax.nets import ConditionGroup, NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot

OBS, ACT = 40, 7
GROUPS = (ConditionGroup("c1", ((10, 20),)), ConditionGroup("c2", ((25, 31), (35, 40))))
CASES = {
    "mlp": NetworkConfig(kind="mlp", actor_hidden=(32, 16), critic_hidden=(8,)),
    "mlp_ln_tanh": NetworkConfig(kind="mlp", actor_hidden=(24,), critic_hidden=(8,),
                                 activation="tanh", layer_norm=True),
    "moe": NetworkConfig(kind="moe", actor_hidden=(16, 16), critic_hidden=(8,), num_experts=3),
    "moe_gate_ln_swish": NetworkConfig(kind="moe", actor_hidden=(16,), critic_hidden=(8,),
                                       num_experts=4, gate_hidden=(12,), layer_norm=True,
                                       activation="swish"),
    "dmoe": NetworkConfig(kind="dmoe", actor_hidden=(16, 16), critic_hidden=(8,),
                          condition_groups=GROUPS),
    "dmoe_const_gelu": NetworkConfig(kind="dmoe", actor_hidden=(16,), critic_hidden=(8,),
                                     condition_groups=GROUPS, dmoe_fusion="constant",
                                     activation="gelu", layer_norm=True),
    "dmoe_gate_relu": NetworkConfig(kind="dmoe", actor_hidden=(16,), critic_hidden=(8,),
                                    condition_groups=GROUPS, gate_hidden=(8,),
                                    activation="relu"),
}


def _random_params(network, seed: int):
    """Random parameters in the network's own structure (shapes from ``jax.eval_shape``, so
    nothing compiles); biases, LayerNorm scales and fusion logits are all non-trivial."""
    shapes = jax.eval_shape(network.init, jax.random.PRNGKey(0))
    rng = np.random.default_rng(seed)

    def draw(x):
        fan_in = x.shape[-2] if len(x.shape) >= 2 else 1
        return jnp.asarray(rng.normal(size=x.shape) / np.sqrt(fan_in), jnp.float32)

    return jax.tree.map(draw, shapes)


def _norm(size: int, seed: int):
    rng = np.random.default_rng(seed)
    state = running_statistics.init_state(jnp.zeros(size))
    return state.replace(mean=jnp.asarray(rng.normal(size=size), jnp.float32),
                         std=jnp.asarray(rng.uniform(0.5, 2.0, size), jnp.float32))


@pytest.mark.parametrize("case", list(CASES))
def test_numpy_policy_matches_jax(case):
    cfg = CASES[case]
    network = make_actor_critic(cfg, OBS, 9, ACT)
    params = _random_params(network, 0)
    norm = _norm(OBS, 1)

    def teacher_policy(obs):  # the body of ghost_jax.teacher.train.make_train's policy()
        mean, extras = network.actor_apply(params, running_statistics.normalize(obs, norm))
        return mean, extras

    obs = np.random.default_rng(2).normal(size=(64, OBS)).astype(np.float32) * 2.0
    want, want_extras = jax.jit(teacher_policy)(obs)
    from ghost_jax.export.numpy_policy import NumpyPolicy

    flat = flatten_params({"actor": params["actor"]})
    from ghost_jax.nets import config_to_dict

    policy = NumpyPolicy(config_to_dict(cfg), flat, np.asarray(norm.mean), np.asarray(norm.std))
    got, got_extras = policy.forward(obs)
    assert got.shape == (64, ACT)
    assert float(np.std(np.asarray(want))) > 0.1  # the check is not vacuous
    np.testing.assert_allclose(got, np.asarray(want), atol=1e-5, rtol=1e-5)
    for name, value in want_extras.items():
        np.testing.assert_allclose(got_extras[name], np.asarray(value), atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(policy(obs[0]), np.asarray(want)[0], atol=1e-5, rtol=1e-5)


@pytest.fixture(scope="module")
def g1_policy():
    """A PolicyFile of a small random ΔMoE actor on the real G1 actor observation."""
    spec = load_robot("g1")
    env_cfg = TrackingConfig(future_steps=(1, 3))
    actor_spec = O.actor_spec(env_cfg, spec.num_joints)
    s = actor_spec.slices()
    groups = (ConditionGroup("joints", ((s["ref_joint_pos"].start, s["ref_joint_vel"].stop),)),
              ConditionGroup("anchor", ((s["ref_anchor_pos"].start, s["ref_anchor_ori"].stop),)))
    cfg = NetworkConfig(kind="dmoe", actor_hidden=(32,), critic_hidden=(8,),
                        condition_groups=groups)
    network = make_actor_critic(cfg, actor_spec.size, 11, spec.num_joints)
    params = _random_params(network, 3)
    norm = _norm(actor_spec.size, 4)
    pf = build_policy_file(cfg, params, spec, env_cfg, actor_spec, np.asarray(norm.mean),
                           np.asarray(norm.std), source={"note": "test"})
    return pf, network, params, norm


def test_round_trip(tmp_path, g1_policy):
    pf, network, params, norm = g1_policy
    path = save_policy_file(pf, tmp_path / "policy")  # no suffix: written as given
    assert path.name == "policy" and path.is_file()
    loaded = load_policy_file(path)
    assert loaded.path == path and loaded.version == VERSION
    assert loaded.network == pf.network and loaded.actor_spec == pf.actor_spec
    assert loaded.joint_names == pf.joint_names and loaded.model_hash == pf.model_hash
    assert loaded.future_steps == (1, 3) and loaded.tracked_bodies == pf.tracked_bodies
    assert loaded.substeps == 4 and loaded.control_dt == pytest.approx(0.02)
    assert loaded.tracking_config() == TrackingConfig(future_steps=(1, 3))
    assert loaded.obs_spec() == O.actor_spec(loaded.tracking_config(), 29)
    assert not any(k.startswith("critic") or k == "log_std" for k in loaded.params)
    for name in ("default_joint_pos", "kp", "kd", "action_scale", "obs_mean", "obs_std"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(pf, name))
    obs = np.random.default_rng(0).normal(size=(8, pf.obs_size)).astype(np.float32)
    want, _ = network.actor_apply(params, running_statistics.normalize(obs, norm))
    np.testing.assert_allclose(loaded.policy()(obs), np.asarray(want), atol=1e-5, rtol=1e-5)
    with np.load(path, allow_pickle=False) as z:  # plain arrays, no pickle anywhere
        meta = json.loads(str(z["meta"][()]))
        assert all(z[k].dtype != object for k in z.files)
    assert meta["format"] == "ghost_jax.policy" and meta["source"]["note"] == "test"


def _half(tree):
    """Parameters rounded to float16 and back: what a half-precision file holds."""
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float16).astype(jnp.float32), tree)


def test_half_precision_file_keeps_numpy_jax_parity(tmp_path, g1_policy, capsys):
    """``export --half``: weights stored as float16 (about half the file), normalisers and
    robot arrays untouched, and the NumPy actor still equals the JAX actor on the rounded
    weights; a policy file needs --half and an OUT to be converted."""
    from ghost_jax.cli.main import main
    from ghost_jax.export.half import half_policy_file

    pf, network, params, norm = g1_policy
    full = save_policy_file(pf, tmp_path / "full.npz")
    half = half_policy_file(full, tmp_path / "half.npz")
    with np.load(tmp_path / "half.npz", allow_pickle=False) as z:
        assert json.loads(str(z["meta"][()]))["weights_dtype"] == "float16"
        assert {z[k].dtype for k in z.files if k.startswith("params/")} == {np.dtype("float16")}
        assert z["obs/std"].dtype == np.float32 and z["robot/kp"].dtype == np.float64
    np.testing.assert_array_equal(half.obs_mean, pf.obs_mean)
    weights = sum(v.nbytes for v in pf.params.values())
    assert (tmp_path / "half.npz").stat().st_size < full.stat().st_size - 0.45 * weights
    obs = np.random.default_rng(0).normal(size=(16, pf.obs_size)).astype(np.float32)
    want, _ = network.actor_apply(_half(params), running_statistics.normalize(obs, norm))
    np.testing.assert_allclose(half.policy()(obs), np.asarray(want), atol=1e-5, rtol=1e-5)
    assert main(["export", str(full), str(tmp_path / "again.npz")]) == 2
    assert "--half" in capsys.readouterr().err
    assert main(["export", str(full), str(tmp_path / "again.npz"), "--half"]) == 0
    assert "float16 weights" in capsys.readouterr().out


def test_half_precision_refuses_weights_beyond_float16(tmp_path, g1_policy):
    from ghost_jax.export.half import half_policy_file

    pf = g1_policy[0]
    key = next(iter(pf.params))
    big = dataclasses.replace(pf, params={**pf.params, key: pf.params[key] * 0 + 1e6})
    path = save_policy_file(big, tmp_path / "big.npz")
    with pytest.raises(PolicyFileError, match="float16's range"):
        half_policy_file(path, tmp_path / "half.npz")
    assert not (tmp_path / "half.npz").exists()


def test_loading_needs_no_jax(tmp_path, g1_policy):
    path = save_policy_file(g1_policy[0], tmp_path / "p.npz")
    code = (
        "import sys, numpy as np\n"
        "from ghost_jax.export import load_policy_file\n"
        f"pf = load_policy_file({str(path)!r})\n"
        "a = pf.policy()(np.zeros(pf.obs_size))\n"
        "assert a.shape == (29,)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'flax')]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _rewrite(src, dst, meta_edit=None, drop=(), nan=()):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in drop}
    for k in nan:
        arrays[k] = np.full_like(arrays[k], np.nan)
    meta = json.loads(str(arrays.pop("meta")[()]))
    if meta_edit:
        meta_edit(meta)
    with open(dst, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    return dst


def test_bad_files_raise_clear_errors(tmp_path, g1_policy):
    good = save_policy_file(g1_policy[0], tmp_path / "good.npz")
    raw = good.read_bytes()
    cases = {}
    cases["missing"] = (tmp_path / "nope.npz", "no such policy file")
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    cases["truncated"] = (tmp_path / "trunc.npz", "truncated or corrupt")
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all" * 10)
    cases["junk"] = (tmp_path / "junk.npz", "truncated or corrupt")
    flipped = bytearray(raw)
    mid = len(raw) // 2
    flipped[mid : mid + 16] = bytes(b ^ 0xFF for b in flipped[mid : mid + 16])
    (tmp_path / "flipped.npz").write_bytes(bytes(flipped))
    cases["corrupt"] = (tmp_path / "flipped.npz", "truncated or corrupt")
    with open(tmp_path / "nometa.npz", "wb") as f:
        np.savez(f, x=np.zeros(3))
    cases["no_meta"] = (tmp_path / "nometa.npz", "no 'meta' entry")

    def version(m):
        m["version"] = 99

    def no_hash(m):
        del m["model_hash"]

    def shape(m):
        m["arrays"]["obs/mean"] = [3]

    cases["version"] = (_rewrite(good, tmp_path / "v.npz", version), "version 99")
    cases["meta_key"] = (_rewrite(good, tmp_path / "k.npz", no_hash), "model_hash")
    cases["array"] = (_rewrite(good, tmp_path / "a.npz", drop=("robot/kp",)), "robot/kp")
    cases["shape"] = (_rewrite(good, tmp_path / "s.npz", shape), "obs/mean")
    bad_param = "params/actor/experts_0/hidden_0/kernel"

    def wrong_kind(m):
        m["network"]["kind"] = "moe"

    cases["params"] = (_rewrite(good, tmp_path / "w.npz", wrong_kind), "do not form")
    cases["param_missing"] = (_rewrite(good, tmp_path / "pm.npz", drop=(bad_param,)),
                              bad_param)
    cases["param_nan"] = (_rewrite(good, tmp_path / "pn.npz", nan=(bad_param,)),
                          f"array {bad_param!r} holds NaN or inf")
    for name, (path, words) in cases.items():
        with pytest.raises(PolicyFileError) as err:
            load_policy_file(path)
        msg = str(err.value)
        assert str(path) in msg, name
        assert words in msg, (name, msg)

    def future_setting(m):  # a file written by another version of the env
        m["env_config"]["terrain"] = "rough"

    newer = load_policy_file(_rewrite(good, tmp_path / "e.npz", future_setting))
    with pytest.raises(PolicyFileError, match="env settings terrain are unknown"):
        newer.tracking_config()


def test_export_from_run_dir(tmp_path, g1_policy):
    """A run directory (config.json + orbax checkpoint) exports to the same actor."""
    import orbax.checkpoint as ocp

    from ghost_jax.teacher import loop
    from ghost_jax.teacher.train import TeacherConfig

    pf, _, params, norm = g1_policy
    cfg_net = load_policy_file(save_policy_file(pf, tmp_path / "ref.npz")).network
    from ghost_jax.nets import config_from_dict

    run = tmp_path / "run"
    cfg = loop.RunConfig(teacher=TeacherConfig(num_envs=4, network=config_from_dict(cfg_net)),
                         env=TrackingConfig(future_steps=(1, 3)), motion_fps=60.0)
    run.mkdir()
    (run / "config.json").write_text(json.dumps(loop.run_config_to_dict(cfg)))
    saved = {"ppo": {"params": params, "step": jnp.int32(7)},
             "actor_norm": {"mean": norm.mean, "std": norm.std, "count": jnp.float32(3)},
             "iteration": jnp.int32(12), "extra": {"ignored": jnp.zeros(3)}}
    with ocp.CheckpointManager((run / "checkpoints").resolve()) as mgr:
        mgr.save(12, args=ocp.args.StandardSave(saved))
        mgr.wait_until_finished()
    out = export_policy(run, tmp_path / "exported.npz")
    loaded = load_policy_file(tmp_path / "exported.npz")
    assert out.source["iteration"] == 12 and loaded.source["env_steps"] == 12 * 4 * 24
    assert loaded.source["motion_fps"] == 60.0  # play/eval read the run's CSVs at its rate
    obs = np.random.default_rng(5).normal(size=(4, pf.obs_size)).astype(np.float32)
    np.testing.assert_allclose(loaded.policy()(obs), pf.policy()(obs), atol=1e-6)
    from ghost_jax.cli.main import main

    assert main(["export", str(run)]) == 0  # default output: RUN_DIR/policy.npz
    np.testing.assert_allclose(load_policy_file(run / "policy.npz").policy()(obs),
                               pf.policy()(obs), atol=1e-6)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        (tmp_path / "empty").mkdir()
        (tmp_path / "empty" / "config.json").write_text((run / "config.json").read_text())
        export_policy(tmp_path / "empty", tmp_path / "x.npz")


def test_play_reads_a_csv_at_the_rate_recorded_at_export(tmp_path, g1_policy, capsys):
    """A G1 CSV carries no frame rate: ``play`` takes the one the run trained with."""
    from ghost_jax.cli.main import main
    from ghost_jax.motion.builtin import make_builtin_clip

    pf, _, _, _ = g1_policy
    clip = make_builtin_clip(load_robot("g1"), "stand")
    rows = np.concatenate([clip.root_pos, clip.root_quat[:, [1, 2, 3, 0]], clip.joint_pos],
                          axis=1)[:12]  # root xyz, quat xyzw, 29 joints
    csv = tmp_path / "stand.csv"
    csv.write_text("\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    path = save_policy_file(dataclasses.replace(pf, source={"motion_fps": 60.0}),
                            tmp_path / "p.npz")
    assert main(["play", str(path), "--motion", str(csv), "--steps", "2"]) == 0
    assert "stand: 2 steps" in capsys.readouterr().out
