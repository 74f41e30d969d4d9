"""``FirstWindow``: the fused prompt -> first-window program against the separate encoder and
sampler, its cache path, and no tracing after load (real MiniLM; skips without it)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.motion_ae import FeatureStats
from ghost_jax.conditioning.text2motion import Text2MotionConfig, sample_window
from ghost_jax.conditioning.text2motion.model import init_denoiser
from ghost_jax.conditioning.text2motion.run import Text2MotionRun, Text2MotionRunConfig
from ghost_jax.student.schedule import cosine_schedule

CFG = Text2MotionConfig(latent_dim=4, text_dim=384, window=16, patch=4, width=32, depth=1,
                        heads=2, diffusion_steps=20, sample_steps=4, max_prefix=8, overlap=4)
PROMPT = "wave the right hand"


@pytest.fixture(scope="module")
def encoder():
    from ghost_jax.conditioning.text import MissingTextDependency, load_text_encoder

    try:
        return load_text_encoder()
    except MissingTextDependency as err:
        pytest.skip(f"text encoder unavailable: {err}")


def _run() -> Text2MotionRun:
    """A generator with random weights everywhere (adaLN-Zero's zeros would hide the text)."""
    net = init_denoiser(CFG, jax.random.PRNGKey(0))
    leaves, tree = jax.tree.flatten(net)
    keys = jax.random.split(jax.random.PRNGKey(1), len(leaves))
    net = jax.tree.unflatten(tree, [x + 0.3 * jax.random.normal(k, x.shape)
                                    for x, k in zip(leaves, keys, strict=True)])
    stats = FeatureStats(mean=jnp.arange(4.0), std=jnp.full(4, 2.0))
    cfg = Text2MotionRunConfig(latent_run="unused", captions="unused", model=CFG)
    return Text2MotionRun(cfg=cfg, net=net, stats=stats, step=0, ae=None, ae_params=None,
                          latent_config={}, text_dim=384)


def test_fused_window_matches_encoder_then_sampler(encoder):
    from ghost_jax.conditioning.text2motion.pipeline import FirstWindow

    run = _run()
    fw = FirstWindow(encoder, run, guidance=2.0, num_steps=3, max_tokens=16)
    assert fw.buckets == [16]
    compiled = (fw._from_ids._cache_size(), fw._from_text._cache_size())
    key = jax.random.PRNGKey(7)
    fused = fw.window(PROMPT, key, use_cache=False)
    text = encoder.embed([PROMPT])
    z = sample_window(CFG, run.net, cosine_schedule(20), key, jnp.asarray(text),
                      jnp.zeros((1, 16, 4)), jnp.zeros((1, 16)), 2.0, 3)
    want = np.asarray(z[0]) * 2.0 + np.arange(4.0)
    assert fused.shape == (16, 4) and np.abs(want).max() > 0.1
    np.testing.assert_allclose(fused, want, rtol=1e-4, atol=1e-4)  # one program vs two
    np.testing.assert_allclose(fw.window(PROMPT, key), fused, rtol=1e-4, atol=1e-4)  # cached
    other = fw.window("squat down twice", key, use_cache=False)
    assert np.abs(other - fused).max() > 1e-3  # the text reaches the window
    # the first prompts after load ran programs compiled at load: no new trace
    assert (fw._from_ids._cache_size(), fw._from_text._cache_size()) == compiled


def test_bad_settings_are_refused(encoder):
    from ghost_jax.conditioning.text2motion.pipeline import FirstWindow

    with pytest.raises(ValueError, match="num_steps 0"):
        FirstWindow(encoder, _run(), num_steps=0)
    with pytest.raises(ValueError, match="guidance -1"):
        FirstWindow(encoder, _run(), guidance=-1.0)
