"""The content + style student (RoboPerform): α = 0 is the content-only student exactly, the
style enters every AdaLN block, and DAgger trains it through the same latent plumbing.

Parameters are random everywhere (the zero-initialised adaLN and output layers too: at
initialisation they would hide any effect of the style). The DAgger test runs on
``StudentProbeEnv`` (nothing simulates): a teacher that is a function of the frame's latent is
learned by a styled student whose content is switched off, so what it learns came through
the style path alone.
"""

from __future__ import annotations

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.student.dagger import (
    StudentConfig,
    StudentLatents,
    init_proprio_norm,
    make_dagger,
    student_latents,
)
from ghost_jax.student.denoiser import DiffusionStudent

A, L, S, P, B = 5, 6, 4, 9, 3


def _random(tree, seed: int):
    rng = np.random.default_rng(seed)
    return jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape) * 0.5, jnp.float32),
                        tree)


def _inputs(seed: int = 0):
    rng = np.random.default_rng(seed)
    f = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    return f(B, A), jnp.array([0, 17, 49]), f(B, L), f(B, P), f(B, S)


def _content_only(params: dict) -> dict:
    """The styled student's parameters without its style layers."""
    den = {k: v for k, v in params["params"]["denoiser"].items() if not k.startswith("style_")}
    return {"params": {**params["params"], "denoiser": den}}


def test_alpha_zero_is_the_content_only_student_exactly():
    net = DiffusionStudent(A, width=16, depth=3, latent_hidden=8, latent_out=4)
    x_t, t, latent, proprio, style = _inputs()
    shapes = jax.eval_shape(net.init, jax.random.PRNGKey(0), x_t, t, latent, proprio, style)
    params = _random(shapes, 1)
    assert {f"style_{i}" for i in range(3)} <= set(params["params"]["denoiser"])
    assert params["params"]["denoiser"]["style_0"]["kernel"].shape == (S, 16)
    apply = jax.jit(net.apply)
    plain = apply(_content_only(params), x_t, t, latent, proprio)
    off = apply(params, x_t, t, latent, proprio, style, 0.0)
    np.testing.assert_array_equal(np.asarray(off), np.asarray(plain))
    half = apply(params, x_t, t, latent, proprio, style, 0.5)
    full = apply(params, x_t, t, latent, proprio, style, 1.0)
    assert not np.allclose(half, plain) and not np.allclose(full, half)
    # α = 1 is the module default (style_strength); α may differ per sample
    np.testing.assert_allclose(apply(params, x_t, t, latent, proprio, style), full, atol=1e-6)
    mixed = apply(params, x_t, t, latent, proprio, style, jnp.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(mixed[0], off[0], atol=1e-6)
    np.testing.assert_allclose(mixed[2], full[2], atol=1e-6)


def test_each_block_gets_the_style():
    """Zeroing one block's style layer changes the output: every block is injected."""
    net = DiffusionStudent(A, width=16, depth=3, latent_hidden=8, latent_out=4)
    x_t, t, latent, proprio, style = _inputs(2)
    params = _random(jax.eval_shape(net.init, jax.random.PRNGKey(0), x_t, t, latent, proprio,
                                    style), 3)
    ref = net.apply(params, x_t, t, latent, proprio, style)
    for i in range(3):
        den = dict(params["params"]["denoiser"])
        den[f"style_{i}"] = jax.tree.map(jnp.zeros_like, den[f"style_{i}"])
        cut = net.apply({"params": {**params["params"], "denoiser": den}}, x_t, t, latent,
                        proprio, style)
        assert not np.allclose(cut, ref), i


def test_dagger_act_alpha_zero_equals_the_content_only_student():
    env = types.SimpleNamespace(action_size=A)
    plain_cfg = StudentConfig(width=16, depth=2)
    styled_cfg = StudentConfig(width=16, depth=2, style_source="latent")
    net = DiffusionStudent(A, width=16, depth=2)
    x_t, _, latent, proprio, style = _inputs(4)
    params = _random(jax.eval_shape(net.init, jax.random.PRNGKey(0), x_t, jnp.zeros(B, int),
                                    latent, proprio, style), 5)
    norm = init_proprio_norm(P)
    seeds = jax.random.split(jax.random.PRNGKey(6), B)
    plain = make_dagger(plain_cfg, env, None).act
    styled = make_dagger(styled_cfg, env, None).act
    both = StudentLatents(latent, style)
    want = np.asarray(plain(_content_only(params), norm, latent, proprio, seeds, 3))
    styled = jax.jit(styled)
    got = np.asarray(styled(params, norm, both, proprio, seeds, 3, 0.0))
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert float(np.std(want)) > 0.05
    other = StudentLatents(latent, style + 1.0)
    np.testing.assert_allclose(styled(params, norm, other, proprio, seeds, 3, 0.0), want,
                               atol=1e-6)  # α = 0: the style is not seen
    assert not np.allclose(styled(params, norm, other, proprio, seeds, 3, 0.5), want)
    # a plain array is its own style; content=False zeroes the content
    own = student_latents(styled_cfg, latent)
    assert own.content is latent and own.style is latent
    no_content = StudentConfig(width=16, depth=2, style_source="latent", content=False)
    z = student_latents(no_content, both)
    assert float(jnp.abs(z.content).max()) == 0.0 and z.style is style


def test_configs_that_cannot_work_are_refused():
    with pytest.raises(ValueError, match="style_source"):
        StudentConfig(style_source="audio")
    with pytest.raises(ValueError, match="MLP student has no style"):
        StudentConfig(kind="mlp", style_source="latent")
    with pytest.raises(ValueError, match="nothing to act on"):
        StudentConfig(content=False)
    with pytest.raises(ValueError, match="content-only student"):
        student_latents(StudentConfig(), StudentLatents(jnp.zeros(2), jnp.zeros(2)))


@pytest.mark.slow  # one DAgger compile: 15-40 s on the shared 2-core CPU
def test_dagger_trains_a_style_only_student_on_the_probe():
    """``content=False``: the teacher ``tanh(W·[h, z_f])`` is reachable only through the style
    (the frame's latent) and the proprio history; 40 iterations cut the held-out error."""
    from ghost_jax.envs.config import default_params
    from ghost_jax.student.dagger import student_inputs
    from ghost_jax.testing.probe_env import StudentProbeEnv

    rng = np.random.default_rng(0)
    latents = jnp.asarray(rng.uniform(-1.0, 1.0, (8, 4)), jnp.float32)
    env = StudentProbeEnv.create(latents, history_frames=2, proprio_size=3, action_size=2)
    w = jnp.asarray(2.0 * rng.normal(size=(env.actor_size, 2)) / np.sqrt(env.actor_size),
                    jnp.float32)

    def teacher_policy(params, obs):
        return jnp.tanh(obs @ params)

    cfg = StudentConfig(history=2, num_envs=32, rollout_steps=2, num_epochs=2,
                        num_minibatches=2, iterations_per_update=40, width=32, depth=1,
                        learning_rate=3e-3, style_source="latent", content=False)
    dagger = make_dagger(cfg, env, teacher_policy)
    cond = StudentLatents(jnp.asarray(rng.normal(size=(8, 3)), jnp.float32), latents)

    @jax.jit
    def held_out_error(state):
        fresh = jax.vmap(env.reset, in_axes=(0, None))(
            jax.random.split(jax.random.PRNGKey(9), 128), default_params(1))
        latent, proprio = student_inputs(env, fresh, cond, cfg.history)
        label = teacher_policy(w, fresh.obs.actor)
        action = dagger.act(state.params, state.proprio_norm, latent, proprio,
                            jax.random.split(jax.random.PRNGKey(3), 128), 0)
        return jnp.mean(jnp.square(action - label))

    state = jax.jit(dagger.init)(jax.random.PRNGKey(0), env, cond)
    assert "style_0" in state.params["params"]["denoiser"]
    before = float(held_out_error(state))
    state, metrics = jax.jit(dagger.update)(state, env, cond, w)
    after = float(held_out_error(state))
    assert np.all(np.isfinite(np.asarray(metrics["student/loss"])))
    assert after < 0.3 * before, (before, after)
