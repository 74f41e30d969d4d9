"""Text-to-motion metrics (numpy). Every definition used in a report is written here.

Retrieval (text → motion), multi-positive:
  Given similarities ``S`` (Q, G) of Q text queries against G motion windows and a boolean
  positive mask ``P`` (Q, G) (window g is a positive of query q iff g is a window of the caption
  segment that q describes), the rank of query q is ``1 + #{g : not P[q, g], S[q, g] >= max_{g'
  in P[q]} S[q, g']}``: the best positive's rank with every tie against it. ``R@k`` is the share
  of queries of rank <= k. Chance level is its expectation under a uniformly random ordering of
  the gallery: ``1 - C(G - n_q, k) / C(G, k)`` for a query with n_q positives, averaged over
  queries.

FID (Fréchet distance) between two sets of embeddings X (n, d), Y (m, d):
  ``||μ_X - μ_Y||² + Tr(Σ_X + Σ_Y - 2 (Σ_X Σ_Y)^{1/2})`` with unbiased (n - 1) covariances.

KID: the unbiased squared MMD with the cubic polynomial kernel ``k(x, y) = (x·y / d + 1)³``
  (Bińkowski et al. 2018), on the whole sets when neither exceeds ``subset_size``, else averaged
  over ``num_subsets`` random subsets of ``min(subset_size, n, m)`` elements of each set.
  Unbiased, so it can be slightly negative.

Bootstrap intervals: resample both sets with replacement ``num_boot`` times, recompute the
  statistic, report the 2.5 and 97.5 percentiles and the mean of the resampled values beside
  the point estimate. Duplicates in a resample inflate FID (and KID less so), so for FID the
  interval can lie above the point estimate; ``boot_mean - value`` shows that bias. Compare
  runs by intervals computed with the same set sizes.

Diversity: the mean Euclidean distance between the embeddings of all unordered pairs of
  distinct motions (Guo et al. 2022 average 300 random pairs; this is the same expectation
  without the sampling noise).
Multimodality: for each text with M >= 2 generated motions, the mean distance over its
  unordered pairs; averaged over those texts (Guo et al. sample 10 pairs of 30 motions).

Foot skating (no evaluator): a foot is in contact at frame t when its sole height is below
  ``contact_height`` (m) at t and t + 1; its horizontal speed there is ``||Δxy|| · fps``.
  ``skate_speed`` is the mean of that speed over contact frames (m/s), ``skate_ratio`` the share
  of contact frames faster than ``skate_speed_threshold``.
Jerk (no evaluator): the third forward difference of body positions,
  ``(p_{t+3} - 3 p_{t+2} + 3 p_{t+1} - p_t) · fps³`` (m/s³, exact for cubics), its norm per body
  and frame; ``jerk_mean`` averages it over bodies and frames, ``jerk_peak`` is the largest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.special import gammaln

from ghost_jax.motion.kinematics import jerk_norm

CONTACT_HEIGHT = 0.05  # m, sole site height below which a foot counts as in contact
SKATE_SPEED = 0.1  # m/s, horizontal speed of a foot in contact that counts as skating


class MetricInputError(ValueError):
    """An input of a text-motion metric has the wrong shape, too few elements, or non-finite
    values."""


def _check_finite(name: str, x: np.ndarray) -> None:
    if not np.all(np.isfinite(x)):
        raise MetricInputError(f"{name} holds NaN or inf")


def retrieval_ranks(sim: np.ndarray, positives: np.ndarray) -> np.ndarray:
    """(Q,) rank (1-based, ties against) of each query's best positive; see the module doc."""
    sim, positives = np.asarray(sim, np.float64), np.asarray(positives, bool)
    if sim.ndim != 2 or sim.shape != positives.shape:
        raise MetricInputError(f"similarities {sim.shape} and positives {positives.shape} must "
                               "be the same (Q, G)")
    _check_finite("similarities", sim)
    if not np.all(positives.any(axis=1)):
        raise MetricInputError(f"queries {np.flatnonzero(~positives.any(axis=1))[:5].tolist()} "
                               "have no positive in the gallery")
    best = np.where(positives, sim, -np.inf).max(axis=1, keepdims=True)
    return 1 + np.sum(~positives & (sim >= best), axis=1)


def recall_at_k(sim: np.ndarray, positives: np.ndarray, ks: Sequence[int] = (1, 2, 3)
                ) -> dict[str, float]:
    """``{"R@k": share of queries whose best positive ranks <= k}``."""
    ranks = retrieval_ranks(sim, positives)
    return {f"R@{k}": float(np.mean(ranks <= k)) for k in ks}


def _log_comb(n: np.ndarray, k: int) -> np.ndarray:
    return gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1)


def chance_recall_at_k(positives: np.ndarray, ks: Sequence[int] = (1, 2, 3)) -> dict[str, float]:
    """Expected ``R@k`` of a random gallery ordering: mean over queries of
    ``1 - C(G - n_q, k) / C(G, k)``."""
    positives = np.asarray(positives, bool)
    g = positives.shape[1]
    n_neg = g - positives.sum(axis=1)
    out = {}
    for k in ks:
        miss = np.where(n_neg >= k, np.exp(_log_comb(n_neg, k) - _log_comb(np.array(g), k)), 0.0)
        out[f"R@{k}"] = float(np.mean(1.0 - miss))
    return out


def _check_sets(x: np.ndarray, y: np.ndarray, min_n: int) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise MetricInputError(f"embedding sets must be (n, d) and (m, d), got {x.shape} and "
                               f"{y.shape}")
    if min(len(x), len(y)) < min_n:
        raise MetricInputError(f"need at least {min_n} embeddings per set, got {len(x)} and "
                               f"{len(y)}")
    _check_finite("embeddings", x)
    _check_finite("embeddings", y)
    return x, y


def _psd_sqrt(cov: np.ndarray) -> np.ndarray:
    """Symmetric square root of a (d, d) PSD matrix (negative rounding eigenvalues clipped)."""
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance(mu1: np.ndarray, cov1: np.ndarray, mu2: np.ndarray, cov2: np.ndarray
                     ) -> float:
    """Fréchet distance of N(mu1, cov1) and N(mu2, cov2).

    ``Tr((Σ1 Σ2)^{1/2}) = Tr((Σ1^{1/2} Σ2 Σ1^{1/2})^{1/2})``, a symmetric PSD square root:
    stable for the rank-deficient covariances of fewer samples than dimensions."""
    s1 = _psd_sqrt(cov1)
    cross = np.linalg.eigvalsh(s1 @ cov2 @ s1)
    diff = mu1 - mu2
    value = diff @ diff + np.trace(cov1) + np.trace(cov2) - 2.0 * np.sqrt(
        np.clip(cross, 0.0, None)).sum()
    return float(max(value, 0.0))


def fid(x: np.ndarray, y: np.ndarray) -> float:
    """FID between embedding sets (n, d) and (m, d), n, m >= 2."""
    x, y = _check_sets(x, y, 2)
    return frechet_distance(x.mean(0), np.cov(x, rowvar=False).reshape(x.shape[1], -1),
                            y.mean(0), np.cov(y, rowvar=False).reshape(y.shape[1], -1))


def polynomial_mmd2(x: np.ndarray, y: np.ndarray) -> float:
    """Unbiased MMD² of (n, d), (m, d) sets with ``k(a, b) = (a·b / d + 1)³``."""
    d = x.shape[1]
    kxx, kyy, kxy = ((a @ b.T / d + 1.0) ** 3 for a, b in ((x, x), (y, y), (x, y)))
    n, m = len(x), len(y)
    return float((kxx.sum() - np.trace(kxx)) / (n * (n - 1))
                 + (kyy.sum() - np.trace(kyy)) / (m * (m - 1)) - 2.0 * kxy.mean())


def kid(x: np.ndarray, y: np.ndarray, num_subsets: int = 10, subset_size: int = 1000,
        seed: int = 0) -> float:
    """KID of the module docstring between (n, d) and (m, d) sets, n, m >= 2."""
    x, y = _check_sets(x, y, 2)
    if max(len(x), len(y)) <= subset_size:
        return polynomial_mmd2(x, y)
    size = min(subset_size, len(x), len(y))
    rng = np.random.default_rng(seed)
    return float(np.mean([polynomial_mmd2(x[rng.choice(len(x), size, replace=False)],
                                          y[rng.choice(len(y), size, replace=False)])
                          for _ in range(num_subsets)]))


def bootstrap(stat: Callable[[np.ndarray, np.ndarray], float], x: np.ndarray, y: np.ndarray,
              num_boot: int = 200, seed: int = 0) -> dict[str, float]:
    """``{"value", "ci_low", "ci_high", "boot_mean"}``: ``stat(x, y)``, the 95 % percentile
    interval and the mean of ``stat`` over ``num_boot`` resamplings (with replacement) of both
    sets."""
    rng = np.random.default_rng(seed)
    boots = [stat(x[rng.integers(0, len(x), len(x))], y[rng.integers(0, len(y), len(y))])
             for _ in range(num_boot)]
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return {"value": float(stat(x, y)), "ci_low": float(lo), "ci_high": float(hi),
            "boot_mean": float(np.mean(boots))}


def _mean_pair_distance(x: np.ndarray) -> float:
    diff = np.linalg.norm(x[:, None] - x[None], axis=-1)
    iu = np.triu_indices(len(x), 1)
    return float(diff[iu].mean())


def diversity(x: np.ndarray) -> float:
    """Mean distance over all unordered pairs of distinct (n, d) embeddings, n >= 2."""
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise MetricInputError(f"diversity needs (n >= 2, d) embeddings, got {x.shape}")
    _check_finite("embeddings", x)
    return _mean_pair_distance(x)


def multimodality(x: np.ndarray, text_ids: np.ndarray) -> float:
    """Mean over texts with >= 2 motions of their mean pair distance; (n, d) embeddings, (n,)
    text index of each."""
    x, text_ids = np.asarray(x, np.float64), np.asarray(text_ids)
    if x.ndim != 2 or text_ids.shape != (len(x),):
        raise MetricInputError(f"multimodality needs (n, d) embeddings and (n,) text ids, got "
                               f"{x.shape} and {text_ids.shape}")
    groups = [x[text_ids == t] for t in np.unique(text_ids)]
    groups = [g for g in groups if len(g) >= 2]
    if not groups:
        raise MetricInputError("multimodality needs a text with at least 2 generated motions")
    return float(np.mean([_mean_pair_distance(g) for g in groups]))


def foot_skating(feet_pos: np.ndarray, fps: float, contact_height: float = CONTACT_HEIGHT,
                 speed_threshold: float = SKATE_SPEED) -> dict[str, float]:
    """``skate_speed`` (m/s), ``skate_ratio`` and ``contact_share`` of (T, F, 3) foot positions.

    NaN speed and ratio when no foot is ever in contact (a floating or jumping window)."""
    feet_pos = np.asarray(feet_pos, np.float64)
    if feet_pos.ndim != 3 or feet_pos.shape[2] != 3 or feet_pos.shape[0] < 2:
        raise MetricInputError(f"foot positions must be (T >= 2, F, 3), got {feet_pos.shape}")
    _check_finite("foot positions", feet_pos)
    low = feet_pos[..., 2] < contact_height
    contact = low[1:] & low[:-1]
    speed = np.linalg.norm(np.diff(feet_pos[..., :2], axis=0), axis=-1) * fps
    if not contact.any():
        return {"skate_speed": float("nan"), "skate_ratio": float("nan"), "contact_share": 0.0}
    return {"skate_speed": float(speed[contact].mean()),
            "skate_ratio": float(np.mean(speed[contact] > speed_threshold)),
            "contact_share": float(contact.mean())}


def jerk(body_pos: np.ndarray, fps: float) -> dict[str, float]:
    """``jerk_mean`` and ``jerk_peak`` (m/s³) of (T >= 4, K, 3) body positions."""
    body_pos = np.asarray(body_pos, np.float64)
    if body_pos.ndim != 3 or body_pos.shape[2] != 3 or body_pos.shape[0] < 4:
        raise MetricInputError(f"body positions must be (T >= 4, K, 3), got {body_pos.shape}")
    _check_finite("body positions", body_pos)
    norm = jerk_norm(body_pos, fps)  # (T - 3, K)
    return {"jerk_mean": float(norm.mean()), "jerk_peak": float(norm.max())}
