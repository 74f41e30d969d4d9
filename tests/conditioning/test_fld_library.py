"""FLD latents of a library: per-clip parity with ``FLDEncoder.encode``, and the streamed online
fallback against ``encoder.fallback_update`` applied step after step.

The encoder is random (``FLDEncoder.init`` with θ stats of the test's choosing: nothing
trains); the library is two built-in clips cut short.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.fld.encoder import FLDEncoder, FLDEncoderParams, fallback_update
from ghost_jax.conditioning.fld.features import fld_features
from ghost_jax.conditioning.fld.library import (
    clip_firsts,
    hold_rejected,
    library_latents,
    library_parameters,
)
from ghost_jax.conditioning.fld.model import PAE, PeriodicParams
from ghost_jax.conditioning.motion_ae import FeatureStats, clip_windows
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.robots import load_robot

H, C, K = 5, 2, 3


@pytest.fixture(scope="module")
def setup():
    spec = load_robot("g1")
    clips = [dataclasses.replace(c, root_pos=c.root_pos[:n], root_quat=c.root_quat[:n],
                                 joint_pos=c.joint_pos[:n])
             for c, n in zip(load_clips(spec, ("step_in_place", "squat")), (30, 22), strict=True)]
    lib = build_library(clips, spec)
    x = np.asarray(fld_features(lib))
    model = PAE(num_features=x.shape[1], window=H, channels=C, hidden=(6,), dt=1 / lib.fps)
    enc = FLDEncoder(model)
    base = enc.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    stats = FeatureStats(mean=jnp.asarray(x.mean(0)), std=jnp.asarray(x.std(0) + 0.1))
    params = FLDEncoderParams(base.fld.replace(stats=stats),
                              jnp.asarray(rng.normal(size=3 * C), jnp.float32),
                              jnp.asarray(rng.uniform(0.5, 2.0, 3 * C), jnp.float32))
    return enc, params, lib, x


def test_library_latents_are_each_clips_encoding(setup):
    enc, params, lib, x = setup
    z = np.asarray(library_latents(enc, params, lib))
    assert z.shape == (x.shape[0], 5 * C)
    for s, n in zip(np.asarray(lib.clip_start), np.asarray(lib.clip_length), strict=True):
        np.testing.assert_allclose(z[s : s + n], enc.encode(params, x[s : s + n]), atol=1e-5)


def test_hold_rejected_formula():
    p = PeriodicParams(*(jnp.asarray(v, jnp.float32)[:, None] for v in
                         ([1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0], [0.0, 0.0, 0.0, 0.0],
                          [0.1, 0.2, 0.3, 0.4])))
    out = hold_rejected(p, jnp.asarray([True, False, False, True]), 0.5)
    # steps 1 and 2 keep step 0's θ (f = 1, a = 5); its phase advances 0.5 per step
    np.testing.assert_allclose(out.f[:, 0], [1.0, 1.0, 1.0, 4.0])
    np.testing.assert_allclose(out.a[:, 0], [5.0, 5.0, 5.0, 8.0])
    np.testing.assert_allclose(out.phase[:, 0], [0.1, 0.6, 1.1, 0.4], rtol=1e-6)


def test_streamed_fallback_matches_fallback_update(setup):
    enc, params, lib, x = setup
    model = enc.model
    p_all, acc_all = library_parameters(enc, params, lib, fallback_steps=0)
    assert acc_all.all()
    # A threshold inside the spread of the errors, so that some steps keep the previous θ.
    from ghost_jax.conditioning.fld.encoder import dynamics_error

    s, n = int(lib.clip_start[0]), int(lib.clip_length[0])
    seqs = clip_windows(x[s : s + n], H + K - 1)
    errors = np.asarray(jax.vmap(lambda q: dynamics_error(model, params.fld, q, K)[0])(seqs))
    threshold = float(np.median(errors))
    p, accepted = library_parameters(enc, params, lib, K, threshold)
    assert accepted[clip_firsts(lib)].all()
    assert 0 < (~accepted[s : s + n]).sum() < n - 1
    back = model.dt * (H - 1) / 2  # the encoder's phase is at the window's first frame
    update = jax.jit(lambda prev, q: fallback_update(model, params.fld, prev, 1.0, q, K,
                                                     threshold))
    prev = None
    for t in range(n):
        if t == 0:  # a clip's first step takes its window
            _, centred = dynamics_error(model, params.fld, seqs[0], K)
        else:
            centred, ok, _ = update(prev, seqs[t])
            assert bool(ok) == accepted[s + t]
        want = centred._replace(phase=centred.phase - centred.f * back)
        for got, ref in zip(p, want, strict=True):
            np.testing.assert_allclose(got[s + t], ref, atol=1e-5)
        prev = centred
    z = np.asarray(library_latents(enc, params, lib, K, threshold))
    np.testing.assert_allclose(z, enc.latent(params, p), atol=1e-6)
    # Where every step is accepted, the stream is the plain encoding.
    everything = library_parameters(enc, params, lib, K, np.inf)[0]
    for a, b in zip(everything, p_all, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-5)


def test_bad_fallback_steps(setup):
    enc, params, lib, _ = setup
    with pytest.raises(ValueError, match="fallback steps -1"):
        library_parameters(enc, params, lib, -1)
