"""NumPy student: schedule numbers, parity with the JAX DAgger ``act`` (diffusion k = 1, 2, 4 and
MLP), proprio normalisation, validation, and inference without JAX.

Students are small (W = 32, depth 2) with random parameters everywhere (the zero-initialised
adaLN and output layers too, which would otherwise hide modulation bugs) and random proprio
statistics (both sides get the raw proprio and normalise it). The JAX side is
``make_dagger(...).act``, the function the student is trained and evaluated with; it reads only
``env.action_size`` when built, so a stand-in env is enough and nothing simulates.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.export.numpy_student import (
    StudentArch,
    build_student,
    cosine_alphas_cumprod,
    ddim_coefficients,
    ddim_timesteps,
    student_params,
    timestep_embedding,
)
from ghost_jax.student import denoiser, sampler
from ghost_jax.student.dagger import StudentConfig, init_proprio_norm, make_dagger
from ghost_jax.student.denoiser import DiffusionStudent
from ghost_jax.student.mlp_student import MLPStudent
from ghost_jax.student.schedule import cosine_schedule

A, L, P, B = 7, 8, 12, 5
SMALL = dict(width=32, depth=2, mlp_hidden=(32, 16))


def _random_variables(net, *inputs, seed: int = 0) -> dict:
    """Random variables of ``net`` (shapes from ``jax.eval_shape``: nothing compiles); every
    leaf, biases and zero-initialised layers included, ~ N(0, 1/fan_in)."""
    shapes = jax.eval_shape(net.init, jax.random.key(0), *inputs)
    rng = np.random.default_rng(seed)

    def draw(x):
        fan_in = x.shape[0] if len(x.shape) == 2 else 4
        return jnp.asarray(rng.normal(size=x.shape) / np.sqrt(fan_in), jnp.float32)

    return jax.tree.map(draw, shapes)


def _norm(seed: int = 0):
    """Proprio running statistics (P,) with a random mean and std."""
    rng = np.random.default_rng(seed)
    return init_proprio_norm(P).replace(
        mean=jnp.asarray(rng.normal(size=P), jnp.float32),
        std=jnp.asarray(rng.uniform(0.3, 3.0, P), jnp.float32))


def _student(cfg: StudentConfig):
    """(JAX variables, proprio statistics, NumPy student) of the student ``cfg`` describes."""
    lat, pro = jnp.zeros((1, L)), jnp.zeros((1, P))
    if cfg.kind == "mlp":
        variables = _random_variables(MLPStudent(A, hidden=cfg.mlp_hidden), lat, pro)
    else:
        net = DiffusionStudent(A, width=cfg.width, depth=cfg.depth)
        variables = _random_variables(net, jnp.zeros((1, A)), jnp.zeros((1,), jnp.int32), lat,
                                      pro)
    norm = _norm()
    arch = StudentArch.from_config(cfg, A)
    return variables, norm, build_student(arch, student_params(variables, norm))


def _inputs(seed: int = 1):
    rng = np.random.default_rng(seed)
    latent = rng.normal(size=(B, L)).astype(np.float32)
    proprio = (2.0 * rng.normal(size=(B, P))).astype(np.float32)
    return latent, proprio, jax.random.split(jax.random.PRNGKey(seed), B)


def _dagger_noise(seeds: jax.Array, step: int) -> np.ndarray:
    """x_T (B, A) that DAgger's ``act`` draws: ``normal(fold_in(seed, step), (A,))`` per env."""
    one = lambda s: jax.random.normal(jax.random.fold_in(s, step), (A,))  # noqa: E731
    return np.asarray(jax.vmap(one)(seeds))


def test_ddim_coefficients_match_jax_steps():
    """The folded (c_x, c_0) of each η = 0 step equal the JAX sampler's x0 → ε → x_t' path."""
    for k in (1, 2, 3, 4, 10):
        steps = ddim_timesteps(50, k)
        assert steps[0] == 49 and (k == 1 or steps[-1] == 0) and np.all(np.diff(steps) < 0)
    with pytest.raises(ValueError):
        ddim_timesteps(50, 51)
    sched, steps = cosine_schedule(50), ddim_timesteps(50, 4)
    coef = ddim_coefficients(cosine_alphas_cumprod(50), steps)
    x_t, x0 = np.random.default_rng(0).normal(size=(2, 3, A)).astype(np.float32)
    for (t, t_next), (c_x, c_0) in zip(itertools.pairwise(steps), coef, strict=True):
        want = sampler.ddim_step(sched, x_t, int(t), x0, sched.alphas_cumprod[t_next])
        np.testing.assert_allclose(c_x * x_t + c_0 * x0, np.asarray(want), atol=2e-6)
    ts = np.arange(50)
    np.testing.assert_allclose(timestep_embedding(ts, 64),
                               np.asarray(denoiser.timestep_embedding(jnp.asarray(ts), 64)),
                               atol=1e-6)


@pytest.mark.parametrize("k", [1, 2, 4])
def test_diffusion_student_matches_dagger_act(k):
    cfg = StudentConfig(ddim_steps=k, **SMALL)
    variables, norm, student = _student(cfg)
    latent, proprio, seeds = _inputs()
    step = 11
    act = make_dagger(cfg, types.SimpleNamespace(action_size=A), None).act
    want = np.asarray(jax.jit(act)(variables, norm, latent, proprio, seeds, step))
    noise = _dagger_noise(seeds, step)
    got = student.act(latent, proprio, noise)
    assert got.shape == (B, A) and got.dtype == np.float32
    assert float(np.std(want)) > 0.1  # not vacuous
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(student(latent[:1], proprio[:1], noise[:1]), want[:1],
                               atol=1e-5, rtol=1e-5)  # batch 1
    assert student.timesteps.tolist() == sampler.ddim_timesteps(50, k).tolist()


def test_mlp_student_matches_dagger_act():
    cfg = StudentConfig(kind="mlp", **SMALL)
    variables, norm, student = _student(cfg)
    latent, proprio, seeds = _inputs(2)
    act = make_dagger(cfg, types.SimpleNamespace(action_size=A), None).act
    want = np.asarray(jax.jit(act)(variables, norm, latent, proprio, seeds, 0))
    assert float(np.std(want)) > 0.1
    np.testing.assert_allclose(student.act(latent, proprio), want, atol=1e-5, rtol=1e-5)
    # Parameters without statistics (files from before normalisation): raw proprio, as the
    # JAX student with identity statistics.
    raw = build_student(StudentArch.from_config(cfg, A), student_params(variables))
    assert raw.proprio_mean is None
    np.testing.assert_allclose(raw.act(latent, proprio), np.asarray(jax.jit(act)(
        variables, init_proprio_norm(P), latent, proprio, seeds, 0)), atol=1e-5, rtol=1e-5)
    assert not np.allclose(raw.act(latent, proprio), want, atol=1e-3)  # the stats matter


def test_mismatched_config_raises():
    cfg = StudentConfig(**SMALL)
    variables, norm, _ = _student(cfg)
    flat = student_params(variables, norm)
    for bad in (dict(width=64), dict(depth=3), dict(action_dim=A + 1), dict(kind="mlp")):
        arch = StudentArch.from_config(cfg, bad.pop("action_dim", A), **bad)
        with pytest.raises(ValueError):
            build_student(arch, flat)
    missing = {k: v for k, v in flat.items() if "cond_proj" not in k}
    with pytest.raises(ValueError, match="lack"):
        build_student(StudentArch.from_config(cfg, A), missing)
    with pytest.raises(ValueError, match="noise"):
        build_student(StudentArch.from_config(cfg, A), flat).act(*_inputs()[:2])
    bad_norm = {**flat, "student/proprio_norm/std": flat["student/proprio_norm/std"][:-1]}
    with pytest.raises(ValueError, match="proprio statistics"):
        build_student(StudentArch.from_config(cfg, A), bad_norm)


def test_inference_needs_no_jax(tmp_path):
    cfg = StudentConfig(ddim_steps=2, **SMALL)
    variables, norm, student = _student(cfg)
    latent, proprio, _ = _inputs()
    noise = np.ones((B, A), np.float32)
    np.savez(tmp_path / "s.npz", **student_params(variables, norm))
    np.save(tmp_path / "want.npy", student.act(latent, proprio, noise))
    code = (
        "import sys, numpy as np\n"
        "from ghost_jax.export.numpy_student import StudentArch, build_student\n"
        f"z = np.load({str(tmp_path / 's.npz')!r})\n"
        f"s = build_student(StudentArch({A}, width=32, depth=2), {{k: z[k] for k in z.files}})\n"
        f"rng = np.random.default_rng(1)\n"
        f"lat, pro = rng.normal(size=({B}, {L})), 2.0 * rng.normal(size=({B}, {P}))\n"
        f"got = s.act(lat, pro, np.ones(({B}, {A}), np.float32))\n"
        f"assert np.array_equal(got, np.load({str(tmp_path / 'want.npy')!r}))\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'flax')]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


S = 6  # style latent width (audio latents of another width than the content's)


def _styled_student(cfg: StudentConfig):
    """(JAX variables, statistics, NumPy student) of a content + style diffusion student."""
    net = DiffusionStudent(A, width=cfg.width, depth=cfg.depth)
    variables = _random_variables(net, jnp.zeros((1, A)), jnp.zeros((1,), jnp.int32),
                                  jnp.zeros((1, L)), jnp.zeros((1, P)), jnp.zeros((1, S)))
    norm = _norm()
    arch = StudentArch.from_config(cfg, A, style_dim=S)
    return variables, norm, build_student(arch, student_params(variables, norm))


@pytest.mark.parametrize("k,content", [(1, True), (2, True), (2, False)])
def test_styled_student_matches_dagger_act(k, content):
    """Content + style: the NumPy student equals DAgger's ``act`` at α = 0, 0.5, 1 (one
    compile: α is traced), and at α = 0 it equals the content-only NumPy student."""
    from ghost_jax.student.dagger import StudentLatents

    cfg = StudentConfig(ddim_steps=k, style_source="latent", style_strength=0.7,
                        content=content, **SMALL)
    variables, norm, student = _styled_student(cfg)
    assert student.arch.style_strength == 0.7 and student.arch.content is content
    latent, proprio, seeds = _inputs(3)
    style = np.random.default_rng(4).normal(size=(B, S)).astype(np.float32)
    act = jax.jit(make_dagger(cfg, types.SimpleNamespace(action_size=A), None).act)
    noise = _dagger_noise(seeds, 5)
    outs = {}
    for alpha in (0.0, 0.5, 1.0):
        want = np.asarray(act(variables, norm, StudentLatents(latent, style), proprio, seeds, 5,
                              alpha))
        got = student.act(latent, proprio, noise, style, alpha)
        np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)
        outs[alpha] = got
    assert float(np.std(outs[1.0])) > 0.1 and not np.allclose(outs[0.5], outs[0.0], atol=1e-3)
    default = np.asarray(act(variables, norm, StudentLatents(latent, style), proprio, seeds, 5))
    np.testing.assert_allclose(student.act(latent, proprio, noise, style), default, atol=1e-5,
                               rtol=1e-5)  # no α: the exported strength
    # α = 0 is the content-only student built from the same parameters minus the style layers
    den = {n: v for n, v in variables["params"]["denoiser"].items() if not n.startswith("style_")}
    plain = {"params": {**variables["params"], "denoiser": den}}
    plain_arch = StudentArch.from_config(StudentConfig(ddim_steps=k, **SMALL), A)
    plain_student = build_student(plain_arch, student_params(plain, norm))
    lat = latent if content else np.zeros_like(latent)
    np.testing.assert_allclose(outs[0.0], plain_student.act(lat, proprio, noise), atol=1e-6)
    if not content:  # the content latent is not seen
        np.testing.assert_array_equal(student.act(latent + 1.0, proprio, noise, style, 0.5),
                                      outs[0.5])


def test_styled_student_validation():
    cfg = StudentConfig(style_source="latent", **SMALL)
    variables, norm, student = _styled_student(cfg)
    flat = student_params(variables, norm)
    latent, proprio, _ = _inputs()
    noise = np.zeros((B, A), np.float32)
    with pytest.raises(ValueError, match="style input"):
        student.act(latent, proprio, noise)
    with pytest.raises(ValueError, match="style of shape"):
        student.act(latent, proprio, noise, np.zeros((B, S + 1)))
    with pytest.raises(ValueError, match="style_dim 0"):
        build_student(StudentArch.from_config(cfg, A), flat)
    with pytest.raises(ValueError, match="style_0/kernel"):
        build_student(StudentArch.from_config(cfg, A, style_dim=S + 1), flat)
    no_block = {k: v for k, v in flat.items() if "style_1" not in k}
    with pytest.raises(ValueError, match="one per block"):
        build_student(StudentArch.from_config(cfg, A, style_dim=S), no_block)
