"""A student conditioned on FLD latents, exported: the NumPy FLD encoder against JAX (windows,
dynamics error, library latents with and without the online fallback), the file's round trip,
and CPU-MuJoCo playback of it.

Everything is random (shapes from ``jax.eval_shape``, nothing trains): the teacher actor, a
diffusion student (W = 32, depth 1) reading 5C = 10 latents, and the FLD encoder (H = 5,
C = 2, hidden 6) with random feature and θ statistics.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.fld.encoder import FLDEncoder, FLDEncoderParams, dynamics_error
from ghost_jax.conditioning.fld.features import fld_features
from ghost_jax.conditioning.fld.library import library_latents as jax_latents
from ghost_jax.conditioning.fld.model import PAE
from ghost_jax.conditioning.motion_ae import FeatureStats, library_windows
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.eval.mujoco_sim import evaluate_mujoco
from ghost_jax.export import (
    build_policy_file,
    build_student_file,
    library_latents,
    load_student_file,
    save_student_file,
)
from ghost_jax.export.numpy_student import StudentArch
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.nets import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot
from ghost_jax.student.dagger import StudentConfig
from ghost_jax.student.denoiser import DiffusionStudent

STUDENT = StudentConfig(kind="diffusion", history=1, width=32, depth=1, diffusion_steps=10,
                        ddim_steps=2)
H, C, K = 5, 2, 3


def _random(shapes, rng, scale=0.1):
    return jax.tree.map(lambda x: jnp.asarray(scale * rng.normal(size=x.shape), jnp.float32),
                        shapes)


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    """(student file path, FLD encoder, its params, library)."""
    spec = load_robot("g1")
    rng = np.random.default_rng(0)
    env_cfg = TrackingConfig(future_steps=(1,))
    actor_spec = O.actor_spec(env_cfg, spec.num_joints)
    net_cfg = NetworkConfig(kind="mlp", actor_hidden=(16,), critic_hidden=(8,))
    network = make_actor_critic(net_cfg, actor_spec.size, 8, spec.num_joints)
    teacher = build_policy_file(net_cfg, _random(jax.eval_shape(
        network.init, jax.random.PRNGKey(0)), rng), spec, env_cfg, actor_spec,
        source={"motions": ["builtin"]})
    clips = [dataclasses.replace(c, root_pos=c.root_pos[:n], root_quat=c.root_quat[:n],
                                 joint_pos=c.joint_pos[:n])
             for c, n in zip(load_clips(spec, ("step_in_place", "squat")), (24, 16), strict=True)]
    lib = build_library(clips, spec)
    x = np.asarray(fld_features(lib))
    enc = FLDEncoder(PAE(num_features=x.shape[1], window=H, channels=C, hidden=(6,),
                         dt=1 / lib.fps))
    base = enc.init(jax.random.PRNGKey(1))
    params = FLDEncoderParams(
        base.fld.replace(stats=FeatureStats(mean=jnp.asarray(x.mean(0)),
                                            std=jnp.asarray(x.std(0) + 0.1))),
        jnp.asarray(rng.normal(size=3 * C), jnp.float32),
        jnp.asarray(rng.uniform(0.5, 2.0, 3 * C), jnp.float32))
    p = sum(O.proprio_sizes(spec.num_joints).values())
    a = spec.num_joints
    variables = _random(jax.eval_shape(
        DiffusionStudent(a, width=STUDENT.width, depth=STUDENT.depth).init,
        jax.random.PRNGKey(0), jnp.zeros((1, a)), jnp.zeros((1,), jnp.int32),
        jnp.zeros((1, enc.latent_dim)), jnp.zeros((1, p))), rng, 0.3)
    sf = build_student_file(teacher, StudentArch.from_config(STUDENT, teacher.action_size),
                            variables, enc, params, lib.fps, history=STUDENT.history,
                            fallback_steps=K)
    path = save_student_file(sf, tmp_path_factory.mktemp("fld_student") / "student.npz")
    return path, enc, params, lib


def test_round_trip_and_window_latents(parts):
    path, enc, params, lib = parts
    sf = load_student_file(path)
    assert sf.encoder_kind == "fld" and sf.latent_dim == 5 * C
    assert sf.encoder["fallback_steps"] == K and sf.encoder["window"] == H
    windows = np.asarray(library_windows(lib, H, fld_features(lib)))
    np.testing.assert_allclose(sf.encode_windows(windows), enc.latent(
        params, enc.parameters(params, windows)), atol=2e-5)


def test_numpy_dynamics_error_and_library_latents_match_jax(parts):
    path, enc, params, lib = parts
    sf = load_student_file(path)
    seqs = np.asarray(library_windows(lib, H + K - 1, fld_features(lib)))
    want = np.asarray(jax.vmap(lambda s: dynamics_error(enc.model, params.fld, s, K)[0])(seqs))
    got = sf.fld().dynamics_error(seqs)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
    # A threshold inside the errors' spread: some steps keep their previous θ.
    threshold = float(np.median(want))
    held = dataclasses.replace(sf, encoder={**sf.encoder, "fallback_threshold": threshold})
    for f, steps in ((held, K), (dataclasses.replace(
            sf, encoder={**sf.encoder, "fallback_steps": 0}), 0)):
        np.testing.assert_allclose(
            library_latents(f, lib), jax_latents(enc, params, lib, steps, threshold), atol=5e-5)
    plain = np.asarray(jax_latents(enc, params, lib))
    assert np.abs(library_latents(held, lib) - plain).max() > 1e-3  # the fallback acted


def test_mujoco_playback_of_an_fld_student(parts):
    path, _, _, lib = parts
    result = evaluate_mujoco(path, lib, max_steps=5)
    assert result["kind"] == "student"
    assert all(np.isfinite(v) for v in result["overall"].values())


@pytest.mark.parametrize("kernel", [3, 4])
def test_conv_same_matches_flax(kernel):
    import flax.linen as nn

    from ghost_jax.export.numpy_fld import conv_same

    conv = nn.Conv(3, kernel_size=(kernel,), padding="SAME")
    x = np.random.default_rng(kernel).normal(size=(2, 7, 5)).astype(np.float32)
    variables = conv.init(jax.random.PRNGKey(0), x)
    p = variables["params"]
    np.testing.assert_allclose(conv_same(x, np.asarray(p["kernel"]), np.asarray(p["bias"])),
                               conv.apply(variables, x), atol=1e-5)
