"""FLD skill samplers and the NumPy EM behind the GMM ones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from ghost_jax.conditioning.fld.gmm import GaussianMixture, GMMError, fit_gmm, fit_gmm_bic
from ghost_jax.conditioning.fld.samplers import (
    MAX_EXPANSIONS,
    ALPGMMSampler,
    GMMSampler,
    OfflineSampler,
    SamplerError,
    UniformSampler,
)


def _two_blobs(rng: np.random.Generator, n: int = 600) -> np.ndarray:
    a = rng.multivariate_normal([0.0, 0.0], [[1.0, 0.5], [0.5, 1.0]], size=n // 3)
    b = rng.multivariate_normal([6.0, -4.0], [[0.5, 0.0], [0.0, 2.0]], size=2 * n // 3)
    return np.concatenate([a, b])


def test_log_prob_matches_scipy():
    gmm = GaussianMixture(np.array([0.3, 0.7]), np.array([[0.0, 1.0], [2.0, -1.0]]),
                          np.array([[[1.0, 0.2], [0.2, 0.5]], [[2.0, -0.3], [-0.3, 1.0]]]))
    x = np.random.default_rng(0).normal(size=(20, 2))
    ref = np.log(0.3 * multivariate_normal([0, 1], gmm.covs[0]).pdf(x)
                 + 0.7 * multivariate_normal([2, -1], gmm.covs[1]).pdf(x))
    np.testing.assert_allclose(gmm.log_prob(x), ref, rtol=1e-10)


def test_em_recovers_two_components_and_bic_picks_two():
    rng = np.random.default_rng(1)
    x = _two_blobs(rng)
    gmm = fit_gmm(x, 2, rng)
    order = np.argsort(gmm.means[:, 0])
    np.testing.assert_allclose(gmm.weights[order], [1 / 3, 2 / 3], atol=0.03)
    np.testing.assert_allclose(gmm.means[order], [[0, 0], [6, -4]], atol=0.25)
    np.testing.assert_allclose(gmm.covs[order[1]], [[0.5, 0], [0, 2.0]], atol=0.3)
    assert fit_gmm_bic(x, range(1, 6), rng).num_components == 2
    with pytest.raises(GMMError, match="finite"):
        fit_gmm(np.array([[np.nan, 0.0]]), 1, rng)


def test_offline_and_uniform_statistics():
    rng = np.random.default_rng(2)
    theta = rng.normal(size=(50, 3))
    draws = OfflineSampler(theta).sample(rng, 2000)
    assert {tuple(r) for r in draws} <= {tuple(r) for r in theta}
    u = UniformSampler(np.array([0.0, -1.0]), np.array([2.0, 1.0]))
    x = u.sample(rng, 20000)
    np.testing.assert_allclose(x.mean(0), [1.0, 0.0], atol=0.03)
    np.testing.assert_allclose(x.std(0), [2 / np.sqrt(12), 2 / np.sqrt(12)], atol=0.02)
    assert u.widen()
    np.testing.assert_allclose([u.lo, u.hi], [[-0.25, -1.25], [2.25, 1.25]])  # ×1.25 about 1, 0
    for _ in range(MAX_EXPANSIONS - 1):
        assert u.widen()
    assert not u.widen()
    with pytest.raises(SamplerError, match="finite"):
        OfflineSampler(np.zeros((0, 3)))


def test_gmm_sampler_statistics_and_widening():
    rng = np.random.default_rng(3)
    gmm = GaussianMixture(np.array([1.0]), np.array([[1.0, 2.0]]), np.array([np.diag([0.25, 4.0])]))
    s = GMMSampler(gmm)
    x = s.sample(rng, 40000)
    np.testing.assert_allclose(x.mean(0), [1.0, 2.0], atol=0.03)
    np.testing.assert_allclose(x.std(0), [0.5, 2.0], rtol=0.02)
    s.widen()
    np.testing.assert_allclose(s.sample(rng, 40000).std(0), [0.625, 2.5], rtol=0.02)
    fitted = GMMSampler.from_theta(_two_blobs(rng), rng, components=2)
    assert fitted.gmm.num_components == 2


def test_alp_is_progress_against_the_nearest_seen_theta():
    s = ALPGMMSampler(UniformSampler(np.zeros(1), np.ones(1)), fit_every=10**9)
    rng = np.random.default_rng(4)
    alp = s.learning_progress(np.array([[0.0], [1.0]]), np.array([0.2, 0.9]))
    np.testing.assert_allclose(alp, [0.0, 0.7])  # first: nothing seen; second vs 0.0 (0.2)
    # θ = 1.0's pair overwrote its neighbour θ = 0.0's stored perf with 0.9
    np.testing.assert_allclose(s.seen_perf, [0.9, 0.9])
    alp = s.learning_progress(np.array([[0.1]]), np.array([0.5]))  # nearest is θ = 0.0
    np.testing.assert_allclose(alp, [0.4])
    np.testing.assert_allclose(s.seen_perf[0], 0.5)  # the neighbour's value is overwritten
    assert not s.update(np.array([[0.5]]), np.array([0.1]), rng)


def test_alp_gmm_samples_where_progress_is():
    """Progress only near θ = 3: after a fit, guided draws concentrate there; ~20 % random."""
    rng = np.random.default_rng(5)
    s = ALPGMMSampler(UniformSampler(np.zeros(1), np.full(1, 10.0)), fit_every=400,
                      components=(2, 3, 4))
    np.testing.assert_allclose(s.sample(rng, 5).shape, (5, 1))  # before a fit: uniform
    theta = rng.uniform(0, 10, size=(400, 1))
    perf = np.where(np.abs(theta[:, 0] - 3) < 0.5, rng.uniform(0, 1, 400), 0.5)
    assert s.update(theta, perf, rng)
    x = s.sample(rng, 5000)[:, 0]
    near = np.mean(np.abs(x - 3) < 1.0)
    assert near > 0.6  # uniform would give 0.2
    assert 0.1 < np.mean((x > 5) & (x < 10)) < 0.3  # the random fifth lands anywhere
