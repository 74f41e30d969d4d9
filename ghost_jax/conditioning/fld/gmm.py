"""Full-covariance Gaussian mixtures fitted by EM (NumPy), for the FLD skill samplers.

scikit-learn is not a dependency of the project and no kept library it uses fits a GMM, so
this is a small, tested EM: k-means++ seeding, responsibilities in log space (log-sum-exp),
a ridge ``reg`` on every covariance, stop when the mean log-likelihood gains less than ``tol``.
``bic`` is Schwarz's criterion, -2·log L + p·log n with p = (k - 1) + k·d + k·d(d + 1)/2.
"""

from __future__ import annotations

import dataclasses

import numpy as np


class GMMError(ValueError):
    """A mixture cannot be fitted to the data given (too few points, NaNs, bad k)."""


@dataclasses.dataclass(frozen=True)
class GaussianMixture:
    """weights (k,), means (k, d), covs (k, d, d)."""

    weights: np.ndarray
    means: np.ndarray
    covs: np.ndarray

    @property
    def num_components(self) -> int:
        return int(self.weights.shape[0])

    def component_log_prob(self, x: np.ndarray) -> np.ndarray:
        """(n, k) log N(x_n | μ_j, Σ_j) + log π_j."""
        x = np.atleast_2d(x)
        d = x.shape[1]
        out = np.empty((x.shape[0], self.num_components))
        for j in range(self.num_components):
            chol = np.linalg.cholesky(self.covs[j])
            sol = np.linalg.solve(chol, (x - self.means[j]).T)  # (d, n)
            logdet = 2.0 * np.sum(np.log(np.diag(chol)))
            out[:, j] = (-0.5 * (np.sum(sol**2, axis=0) + logdet + d * np.log(2 * np.pi))
                         + np.log(self.weights[j]))
        return out

    def log_prob(self, x: np.ndarray) -> np.ndarray:
        """(n,) log density of the mixture."""
        return _logsumexp(self.component_log_prob(x))

    def bic(self, x: np.ndarray) -> float:
        n, d = np.atleast_2d(x).shape
        k = self.num_components
        p = (k - 1) + k * d + k * d * (d + 1) / 2
        return float(-2.0 * np.sum(self.log_prob(x)) + p * np.log(n))

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, d) draws and (n,) their components."""
        comp = rng.choice(self.num_components, size=n, p=self.weights)
        z = rng.standard_normal((n, self.means.shape[1]))
        chol = np.linalg.cholesky(self.covs)  # (k, d, d)
        return self.means[comp] + np.einsum("nij,nj->ni", chol[comp], z), comp

    def scaled(self, factor: float) -> GaussianMixture:
        """The mixture with every std multiplied by ``factor`` (covariances by factor²)."""
        return dataclasses.replace(self, covs=self.covs * factor**2)


def _logsumexp(a: np.ndarray) -> np.ndarray:
    m = a.max(axis=1, keepdims=True)
    return (m + np.log(np.sum(np.exp(a - m), axis=1, keepdims=True)))[:, 0]


def _kmeans_pp(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    centers = [x[rng.integers(len(x))]]
    for _ in range(1, k):
        d2 = np.min(((x[:, None] - np.asarray(centers)[None]) ** 2).sum(-1), axis=1)
        total = d2.sum()
        p = d2 / total if total > 0 else np.full(len(x), 1.0 / len(x))
        centers.append(x[rng.choice(len(x), p=p)])
    return np.asarray(centers)


def fit_gmm(x: np.ndarray, k: int, rng: np.random.Generator, iters: int = 200,
            tol: float = 1e-6, reg: float = 1e-6) -> GaussianMixture:
    """EM fit of a k-component full-covariance mixture to ``x (n, d)``."""
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or not np.all(np.isfinite(x)):
        raise GMMError(f"GMM data must be a finite (n, d) array, got shape {x.shape}")
    n, d = x.shape
    if not 1 <= k <= n:
        raise GMMError(f"GMM with {k} components needs 1 <= k <= n = {n} points")
    eye = reg * np.eye(d)
    means = _kmeans_pp(x, k, rng)
    covs = np.tile(np.cov(x.T).reshape(d, d) + eye, (k, 1, 1))
    gmm = GaussianMixture(np.full(k, 1.0 / k), means, covs)
    last = -np.inf
    for _ in range(iters):
        logp = gmm.component_log_prob(x)  # E step
        ll = _logsumexp(logp)
        resp = np.exp(logp - ll[:, None])  # (n, k)
        nk = resp.sum(0) + 1e-12  # M step
        means = (resp.T @ x) / nk[:, None]
        diff = x[None] - means[:, None]  # (k, n, d)
        covs = np.einsum("kn,kni,knj->kij", resp.T, diff, diff) / nk[:, None, None] + eye
        gmm = GaussianMixture(nk / n, means, covs)
        mean_ll = float(ll.mean())
        if mean_ll - last < tol:
            break
        last = mean_ll
    return gmm


def fit_gmm_bic(x: np.ndarray, ks: range | tuple[int, ...], rng: np.random.Generator,
                **kwargs: float) -> GaussianMixture:
    """The mixture of ``ks`` components (those <= n) with the lowest BIC on ``x``."""
    fits = [fit_gmm(x, k, rng, **kwargs) for k in ks if k <= len(x)]
    if not fits:
        raise GMMError(f"no component count in {tuple(ks)} fits {len(x)} points")
    return min(fits, key=lambda g: g.bic(x))
