"""Skill samplers over the FLD latent parameters θ = (f, a, b) ∈ R^{3C} (method card C).

All run on the host between training iterations (NumPy ``Generator``; a training loop passes
draws to its envs). Each has ``sample(rng, n) -> (n, 3C)``; those with a curriculum have
``widen()`` (at most ``MAX_EXPANSIONS`` times, the report's trigger being every tracking
reward above 0.8 of its maximum, which the caller checks):

* ``OfflineSampler``: a uniform draw from the dataset-encoded θ.
* ``UniformSampler``: U[lo, hi] per dimension; ``widen`` scales the range about its centre
  by 1.25.
* ``GMMSampler``: draws from a GMM fitted to the dataset θ (``gmm.fit_gmm``); ``widen``
  multiplies the variances by 1.25².
* ``ALPGMMSampler``: learning-progress-guided. ``update(theta, perf)`` records pairs; the
  absolute learning progress of a new θ is ALP = |perf - perf(nearest previously seen θ)|
  (the neighbour's stored performance is then overwritten by the new one). Every
  ``fit_every`` new pairs, GMMs with 2..10 components are fitted to [θ, ALP] and the one of
  lowest BIC kept. ``sample``: with probability ``random_fraction`` (0.2) from the fallback
  (uniform) sampler, else from a component picked with probability ∝ its mean ALP, its θ
  marginal. Before the first fit it draws from the fallback only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ghost_jax.conditioning.fld.gmm import GaussianMixture, fit_gmm, fit_gmm_bic

WIDEN = 1.25
MAX_EXPANSIONS = 5


class SamplerError(ValueError):
    """A sampler got data it cannot use."""


def _check_theta(theta: np.ndarray, what: str) -> np.ndarray:
    theta = np.asarray(theta, np.float64)
    if theta.ndim != 2 or theta.shape[0] == 0 or not np.all(np.isfinite(theta)):
        raise SamplerError(f"{what}: θ must be a finite non-empty (n, 3C) array, got "
                           f"shape {theta.shape}")
    return theta


@dataclasses.dataclass
class OfflineSampler:
    """Uniform over the dataset θ (M, 3C)."""

    theta: np.ndarray

    def __post_init__(self) -> None:
        self.theta = _check_theta(self.theta, "offline sampler")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.theta[rng.integers(len(self.theta), size=n)]


@dataclasses.dataclass
class UniformSampler:
    """U[lo, hi] per dimension, widened about the centre by ``WIDEN`` per expansion."""

    lo: np.ndarray
    hi: np.ndarray
    expansions: int = 0

    def __post_init__(self) -> None:
        self.lo, self.hi = np.asarray(self.lo, np.float64), np.asarray(self.hi, np.float64)
        if self.lo.shape != self.hi.shape or np.any(self.hi < self.lo):
            raise SamplerError("uniform sampler: lo and hi must have one shape, lo <= hi")

    @classmethod
    def from_theta(cls, theta: np.ndarray) -> UniformSampler:
        theta = _check_theta(theta, "uniform sampler")
        return cls(theta.min(0), theta.max(0))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.lo, self.hi, size=(n, self.lo.shape[0]))

    def widen(self) -> bool:
        """Scale the range by 1.25 about its centre; False once ``MAX_EXPANSIONS`` are done."""
        if self.expansions >= MAX_EXPANSIONS:
            return False
        centre, half = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo) * WIDEN
        self.lo, self.hi, self.expansions = centre - half, centre + half, self.expansions + 1
        return True


@dataclasses.dataclass
class GMMSampler:
    """Draws from a mixture fitted to the dataset θ; variances ×1.25² per expansion."""

    gmm: GaussianMixture
    expansions: int = 0

    @classmethod
    def from_theta(cls, theta: np.ndarray, rng: np.random.Generator,
                   components: int = 8) -> GMMSampler:
        theta = _check_theta(theta, "GMM sampler")
        return cls(fit_gmm(theta, min(components, len(theta)), rng))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.gmm.sample(rng, n)[0]

    def widen(self) -> bool:
        if self.expansions >= MAX_EXPANSIONS:
            return False
        self.gmm, self.expansions = self.gmm.scaled(WIDEN), self.expansions + 1
        return True


def nearest(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """(q,) index of each query's nearest point (Euclidean; brute force, no faiss)."""
    d2 = ((queries[:, None] - points[None]) ** 2).sum(-1)
    return np.argmin(d2, axis=1)


@dataclasses.dataclass
class ALPGMMSampler:
    """Absolute-learning-progress GMM sampler (module docstring).

    Attributes:
      fallback: the random sampler (uniform or GMM) for the ``random_fraction`` draws.
      random_fraction: probability of a fallback draw (0.2).
      fit_every: new (θ, perf) pairs between refits (the report: 5000).
      components: component counts tried, by BIC.
      seen_theta / seen_perf: every θ seen so far and its latest performance.
      fit_theta / fit_alp: the pairs gathered for the next fit.
      gmm: the mixture over [θ, ALP] (None before the first fit).
    """

    fallback: UniformSampler | GMMSampler
    random_fraction: float = 0.2
    fit_every: int = 5000
    components: tuple[int, ...] = tuple(range(2, 11))
    seen_theta: np.ndarray | None = None
    seen_perf: np.ndarray | None = None
    fit_theta: list = dataclasses.field(default_factory=list)
    fit_alp: list = dataclasses.field(default_factory=list)
    gmm: GaussianMixture | None = None

    def learning_progress(self, theta: np.ndarray, perf: np.ndarray) -> np.ndarray:
        """(n,) ALP of new pairs, each against the nearest θ seen before it (0 for the very
        first); the neighbours' performances are overwritten and the new θ added."""
        theta, perf = _check_theta(theta, "ALP-GMM update"), np.asarray(perf, np.float64)
        if perf.shape != (theta.shape[0],) or not np.all(np.isfinite(perf)):
            raise SamplerError(f"ALP-GMM update: perf must be finite ({theta.shape[0]},), got "
                               f"shape {perf.shape}")
        alp = np.zeros(len(theta))
        for i in range(len(theta)):  # sequential: a pair may be the neighbour of the next
            if self.seen_theta is None:
                self.seen_theta, self.seen_perf = theta[i : i + 1], perf[i : i + 1]
                continue
            j = int(nearest(self.seen_theta, theta[i : i + 1])[0])
            alp[i] = abs(perf[i] - self.seen_perf[j])
            self.seen_perf[j] = perf[i]
            self.seen_theta = np.concatenate([self.seen_theta, theta[i : i + 1]])
            self.seen_perf = np.concatenate([self.seen_perf, perf[i : i + 1]])
        return alp

    def update(self, theta: np.ndarray, perf: np.ndarray, rng: np.random.Generator) -> bool:
        """Record pairs; refit when ``fit_every`` have gathered. True when it refitted."""
        alp = self.learning_progress(theta, perf)
        self.fit_theta.extend(np.asarray(theta, np.float64))
        self.fit_alp.extend(alp)
        if len(self.fit_theta) < self.fit_every:
            return False
        data = np.concatenate([np.asarray(self.fit_theta), np.asarray(self.fit_alp)[:, None]], 1)
        self.gmm = fit_gmm_bic(data, self.components, rng)
        self.fit_theta, self.fit_alp = [], []
        return True

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 3C): fallback draws with probability ``random_fraction`` (all, before a fit)."""
        if self.gmm is None:
            return self.fallback.sample(rng, n)
        alp_mean = np.maximum(self.gmm.means[:, -1], 0.0)
        p = alp_mean / alp_mean.sum() if alp_mean.sum() > 0 else None
        comp = rng.choice(self.gmm.num_components, size=n, p=p)
        d = self.gmm.means.shape[1] - 1
        chol = np.linalg.cholesky(self.gmm.covs[:, :d, :d])  # the θ marginal
        guided = self.gmm.means[comp, :d] + np.einsum("nij,nj->ni", chol[comp],
                                                      rng.standard_normal((n, d)))
        random = rng.random(n) < self.random_fraction
        out = guided
        if random.any():
            out = guided.copy()
            out[random] = self.fallback.sample(rng, int(random.sum()))
        return out
