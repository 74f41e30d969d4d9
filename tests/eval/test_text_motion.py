"""Text-motion evaluator: metrics against hand-computed values, clip splits, the contrastive
loss and encoder, features, save/load and the whole protocol on built-in clips."""

from __future__ import annotations

import dataclasses
import json
import math
import zlib

import chex
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ghost_jax.eval.text_motion import metrics as M
from ghost_jax.eval.text_motion.data import (
    CaptionError,
    WindowConfig,
    as_segment,
    segment_windows,
    window_starts,
)
from ghost_jax.eval.text_motion.features import clip_bodies, frame_features, heading_yaw
from ghost_jax.eval.text_motion.model import (
    EncoderConfig,
    TextMotionEvaluator,
    TrainConfig,
    info_nce,
)
from ghost_jax.eval.text_motion.protocol import (
    ProtocolConfig,
    real_motion_generator,
    run_protocol,
)
from ghost_jax.eval.text_motion.training import (
    fit_evaluator,
    load_evaluator,
    save_evaluator,
)
from ghost_jax.motion.splits import check_disjoint, kfold_clips, train_test_clips


def toy_embed(texts: list[str]) -> np.ndarray:
    """Deterministic stand-in for MiniLM: a fixed random vector per word, summed, unit norm."""
    out = np.zeros((len(texts), 384), np.float32)
    for i, text in enumerate(texts):
        for word in text.lower().split():
            out[i] += np.random.default_rng(zlib.crc32(word.encode())).standard_normal(384)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


# ---------------------------------------------------------------- retrieval


def test_recall_at_k_hand_matrix():
    # 3 queries, 5 gallery windows. Query 0: positives {1, 3}; best positive 3 (0.8) beaten by
    # window 0 (0.9) only -> rank 2. Query 1: positive {2}, 0.5 tied with window 4 -> tie counts
    # against -> rank 2... and window 0 (0.7) above -> rank 3. Query 2: positive {4}, top -> 1.
    sim = np.array([[0.9, 0.1, 0.2, 0.8, 0.0],
                    [0.7, 0.1, 0.5, 0.2, 0.5],
                    [0.1, 0.2, 0.3, 0.4, 0.95]])
    pos = np.zeros_like(sim, bool)
    pos[0, [1, 3]] = pos[1, 2] = pos[2, 4] = True
    np.testing.assert_array_equal(M.retrieval_ranks(sim, pos), [2, 3, 1])
    assert M.recall_at_k(sim, pos) == {"R@1": 1 / 3, "R@2": 2 / 3, "R@3": 1.0}


def test_chance_recall_hand():
    # G = 4: one positive -> R@1 = 1/4, R@2 = 1/2; two positives -> R@1 = 1/2,
    # R@2 = 1 - C(2,2)/C(4,2) = 5/6.
    one = np.array([[True, False, False, False]])
    two = np.array([[True, True, False, False]])
    c1, c2 = M.chance_recall_at_k(one, (1, 2)), M.chance_recall_at_k(two, (1, 2, 3))
    assert c1["R@1"] == pytest.approx(0.25) and c1["R@2"] == pytest.approx(0.5)
    assert c2["R@1"] == pytest.approx(0.5) and c2["R@2"] == pytest.approx(5 / 6)
    assert c2["R@3"] == pytest.approx(1.0)
    # Monte-Carlo check of the closed form on a random mask.
    rng = np.random.default_rng(0)
    mask = rng.random((6, 9)) < 0.3
    mask[:, 0] = True
    mc = np.mean([M.recall_at_k(rng.random(mask.shape), mask)["R@2"] for _ in range(3000)])
    assert mc == pytest.approx(M.chance_recall_at_k(mask)["R@2"], abs=0.02)


def test_retrieval_rejects_queries_without_positive():
    with pytest.raises(M.MetricInputError, match="no positive"):
        M.recall_at_k(np.zeros((2, 3)), np.array([[True, False, False], [False] * 3]))


# ---------------------------------------------------------------- FID / KID


def test_fid_identical_sets_is_zero_and_matches_gaussian_closed_form():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((200, 4))
    assert M.fid(x, x) == pytest.approx(0.0, abs=1e-6)
    # Diagonal Gaussians: ||mu1 - mu2||^2 + sum (s1 - s2)^2 (s = standard deviations).
    mu1, mu2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, -1.0])
    s1, s2 = np.array([1.0, 2.0, 0.5]), np.array([3.0, 1.0, 0.5])
    closed = np.sum((mu1 - mu2) ** 2) + np.sum((s1 - s2) ** 2)
    assert M.frechet_distance(mu1, np.diag(s1**2), mu2, np.diag(s2**2)) == pytest.approx(closed)
    # Equal full covariances: only the means count.
    a = rng.standard_normal((3, 3))
    cov = a @ a.T + np.eye(3)
    assert M.frechet_distance(mu1, cov, mu2, cov) == pytest.approx(np.sum((mu1 - mu2) ** 2))
    # Full covariances: parity with scipy's general matrix square root.
    from scipy import linalg

    b = rng.standard_normal((3, 3))
    cov2 = b @ b.T + 0.5 * np.eye(3)
    ref = (np.sum((mu1 - mu2) ** 2) + np.trace(cov + cov2)
           - 2 * np.trace(np.real(linalg.sqrtm(cov @ cov2))))
    assert M.frechet_distance(mu1, cov, mu2, cov2) == pytest.approx(ref, rel=1e-8)
    # From samples: converges to the closed form.
    xs = mu1 + s1 * rng.standard_normal((40000, 3))
    ys = mu2 + s2 * rng.standard_normal((40000, 3))
    assert M.fid(xs, ys) == pytest.approx(closed, rel=0.02)


def test_kid_hand_example_and_identical_sets():
    x = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    y = np.array([[2.0, 0.0], [0.0, 0.0]])

    def k(a, b):
        return (a @ b / 2 + 1) ** 3

    kxx = sum(k(x[i], x[j]) for i in range(3) for j in range(3) if i != j) / 6
    kyy = sum(k(y[i], y[j]) for i in range(2) for j in range(2) if i != j) / 2
    kxy = sum(k(a, b) for a in x for b in y) / 6
    assert M.kid(x, y) == pytest.approx(kxx + kyy - 2 * kxy)
    rng = np.random.default_rng(1)
    z = rng.standard_normal((300, 8))
    # Identical sets: unbiased MMD² = 2/n (mean off-diagonal k - mean diagonal k), O(1/n).
    kzz = (z @ z.T / 8 + 1) ** 3
    off = (kzz.sum() - np.trace(kzz)) / (300 * 299)
    assert M.kid(z, z) == pytest.approx(2 / 300 * (off - np.trace(kzz) / 300))
    # Two samples of one distribution: ~0, far below a shifted set.
    same = M.kid(z, rng.standard_normal((300, 8)))
    assert abs(same) < 0.05 * M.kid(z, z + 1.0)


def test_bootstrap_interval_brackets_value():
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal((100, 3)), rng.standard_normal((100, 3)) + 0.5
    out = M.bootstrap(M.fid, x, y, num_boot=50)
    assert out["ci_low"] <= out["boot_mean"] <= out["ci_high"] and out["value"] > 0.3
    # Resampling duplicates inflate FID: the bootstrap mean sits above the point estimate.
    assert out["boot_mean"] > out["value"]
    with pytest.raises(M.MetricInputError, match="NaN"):
        M.fid(x, np.full_like(y, np.nan))


def test_diversity_and_multimodality_hand():
    # Unit square corners: 4 sides of 1, 2 diagonals of sqrt(2).
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    assert M.diversity(sq) == pytest.approx((4 + 2 * math.sqrt(2)) / 6)
    # Text 0: two motions 3 apart; text 1: three collinear motions 0, 1, 2 -> (1 + 2 + 1) / 3.
    x = np.array([[0.0], [3.0], [0.0], [1.0], [2.0], [9.0]])
    ids = np.array([0, 0, 1, 1, 1, 2])  # text 2 has one motion: left out
    assert M.multimodality(x, ids) == pytest.approx((3 + 4 / 3) / 2)


# ---------------------------------------------------------------- physics checks


def test_foot_skating_sliding_vs_planted():
    fps, t = 50.0, np.arange(51) / 50.0
    planted = np.zeros((51, 1, 3))
    sliding = np.stack([0.5 * t, np.zeros_like(t), np.zeros_like(t)], -1)[:, None]
    lifted = sliding + np.array([0.0, 0.0, 0.2])  # fast but in the air: not skating
    assert M.foot_skating(planted, fps) == {"skate_speed": 0.0, "skate_ratio": 0.0,
                                            "contact_share": 1.0}
    out = M.foot_skating(sliding, fps)
    assert out["skate_speed"] == pytest.approx(0.5) and out["skate_ratio"] == 1.0
    both = M.foot_skating(np.concatenate([planted, sliding, lifted], axis=1), fps)
    assert both["skate_speed"] == pytest.approx(0.25)
    assert both["skate_ratio"] == pytest.approx(0.5)
    assert both["contact_share"] == pytest.approx(2 / 3)
    assert math.isnan(M.foot_skating(lifted, fps)["skate_speed"])


def test_jerk_of_a_cubic():
    fps = 30.0
    t = np.arange(40) / fps
    a = np.array([2.0, -1.0, 0.5])
    p = (a * t[:, None] ** 3 + 3.0 * t[:, None] ** 2 - t[:, None])[:, None]  # (T, 1, 3)
    out = M.jerk(p, fps)
    assert out["jerk_mean"] == pytest.approx(6 * np.linalg.norm(a), rel=1e-6)
    assert out["jerk_peak"] == pytest.approx(6 * np.linalg.norm(a), rel=1e-6)
    line = np.repeat(t[:, None, None], 3, axis=2)
    assert M.jerk(line, fps)["jerk_peak"] == pytest.approx(0.0, abs=1e-6)


# ---------------------------------------------------------------- splits


def test_kfold_by_clip_has_no_clip_in_two_folds():
    names = [f"clip{i}" for i in range(11)] * 3  # repeated names: one clip, many segments
    folds = kfold_clips(names, 4, seed=3)
    check_disjoint(*folds)
    assert sorted(n for f in folds for n in f) == sorted(set(names))
    assert {len(f) for f in folds} <= {2, 3}
    assert folds == kfold_clips(list(reversed(names)), 4, seed=3)  # deterministic
    train, test = train_test_clips(names, 4, 1, seed=3)
    assert not set(train) & set(test) and set(test) == set(folds[1])
    with pytest.raises(ValueError, match="clip3"):
        check_disjoint(["clip1", "clip3"], ["clip3"])
    with pytest.raises(ValueError, match="num_folds"):
        kfold_clips(names, 12)


def test_window_starts_hand():
    np.testing.assert_array_equal(window_starts(100, 10, 20, 49, 5), [20, 25, 30, 35, 40])
    np.testing.assert_array_equal(window_starts(100, 10, 0, 3, 5), [0])  # short range: centred
    np.testing.assert_array_equal(window_starts(100, 10, 50, 53, 5), [47])
    assert len(window_starts(8, 10, 0, 7, 5)) == 0  # clip shorter than a window


def test_segment_validation():
    assert as_segment(("a", 0.0, 1.0, ["x"], ["y"])).train == ("x",)
    with pytest.raises(CaptionError, match="start_s < end_s"):
        as_segment(("a", 2.0, 1.0, ["x"], ["y"]))


# ---------------------------------------------------------------- loss and encoder


def test_info_nce_hand_values():
    t = jnp.eye(2)
    # Distinct segments, logits = I: each CE = log(1 + e^-1).
    loss = info_nce(t, t, jnp.asarray(1.0), jnp.array([0, 1]))
    assert float(loss) == pytest.approx(math.log(1 + math.exp(-1)), rel=1e-6)
    # Swapped pairing is worse; one segment masks the negatives: loss 0.
    assert float(info_nce(t, t[::-1], jnp.asarray(1.0), jnp.array([0, 1]))) > float(loss)
    assert float(info_nce(t, t[::-1], jnp.asarray(1.0), jnp.array([0, 0]))) == pytest.approx(0.0)


def _toy_classes(rng: np.random.Generator, n: int):
    """Class 0: a 2 Hz sine on features 0-1; class 1: a ramp on features 2-3 (W = 12, F = 6)."""
    t = np.linspace(0, 1, 12)
    x = 0.1 * rng.standard_normal((2 * n, 12, 6))
    phase = rng.uniform(0, 2 * np.pi, n)
    x[:n, :, 0] += np.sin(4 * np.pi * t + phase[:, None])
    x[:n, :, 1] += np.cos(4 * np.pi * t + phase[:, None])
    x[n:, :, 2:4] += (t * rng.uniform(0.5, 1.5, (n, 1)))[..., None]
    return x.astype(np.float32), np.repeat([0, 1], n)


def test_dual_encoder_separates_two_toy_classes(tmp_path):
    rng = np.random.default_rng(0)
    feats, seg = _toy_classes(rng, 24)
    caps = ["wave arms in circles", "rise slowly upward"]
    enc = EncoderConfig(embed_dim=16, text_hidden=(32,), motion_width=16, motion_layers=1,
                        kernel=3)
    windows = WindowConfig(fps=12.0, window_s=1.0)
    ev, hist = fit_evaluator(feats, seg, toy_embed(caps), np.array([0, 1]), ["a", "b"], enc,
                             windows, TrainConfig(steps=90, batch_size=16, log_every=30,
                                                  learning_rate=3e-3), log=lambda s: None)
    assert hist[-1]["loss"] < hist[0]["loss"]
    test_feats, test_seg = _toy_classes(np.random.default_rng(1), 10)
    sim = ev.embed_text(toy_embed(caps)) @ ev.embed_motion(test_feats).T  # (2, 20)
    positives = test_seg[None] == np.array([[0], [1]])
    # Every window is closer to its own class's caption than to the other caption.
    assert np.all((sim[0] > sim[1]) == (test_seg == 0))
    assert M.recall_at_k(sim, positives, (1,))["R@1"] == 1.0
    # A "generator" whose motion is the other class's scores 0, below chance (1/2).
    assert M.recall_at_k(sim, ~positives, (1,))["R@1"] == 0.0
    # Save / load gives the same embeddings.
    save_evaluator(ev, tmp_path / "ev")
    back = load_evaluator(tmp_path / "ev")
    chex.assert_trees_all_close(back.embed_motion(test_feats), ev.embed_motion(test_feats))
    assert back.train_clips == ("a", "b") and back.windows == windows
    with pytest.raises(ValueError, match="already holds"):
        save_evaluator(ev, tmp_path / "ev")


# ---------------------------------------------------------------- features and protocol


@pytest.fixture(scope="module")
def g1():
    from ghost_jax.robots import load_robot

    return load_robot("g1")


def test_features_ignore_heading_and_position(g1):
    from ghost_jax.motion.builtin import make_builtin_clip

    clip = make_builtin_clip(g1, "step_in_place", fps=20.0)
    turn = Rotation.from_euler("z", 1.1)
    moved = dataclasses.replace(
        clip, root_pos=turn.apply(clip.root_pos) + np.array([3.0, -2.0, 0.0]),
        root_quat=(turn * Rotation.from_quat(clip.root_quat[:, [1, 2, 3, 0]])).as_quat()[
            :, [3, 0, 1, 2]])
    f0 = frame_features(clip_bodies(g1, clip, 10.0))
    f1 = frame_features(clip_bodies(g1, moved, 10.0))
    np.testing.assert_allclose(f0, f1, atol=1e-4)
    np.testing.assert_allclose(heading_yaw(moved.root_quat), 1.1, atol=1e-9)
    assert f0.shape == (91, 6 * len(g1.tracked_bodies) + 5)


def test_protocol_on_builtin_clips(g1):
    from ghost_jax.motion.builtin import builtin_clips

    clips = builtin_clips(g1, fps=20.0)
    words = {"stand": "stand still", "raise_arms": "raise arms", "wave_right": "wave hand",
             "squat": "squat down", "step_in_place": "step feet", "twist": "twist torso"}
    segs = []
    for c in clips:
        half = c.duration / 2
        for j, (lo, hi) in enumerate(((0.0, half), (half, c.duration))):
            w = words[c.name]
            segs.append((c.name, lo, hi, (f"{w} part{j}", f"please {w} part{j}"),
                         (f"now {w} part{j}",)))
    windows = WindowConfig(fps=10.0, window_s=1.0, stride_s=0.5)
    cfg = ProtocolConfig(num_folds=2, samples_per_text=2, num_boot=5)
    small = EncoderConfig(embed_dim=16, text_hidden=(32,), motion_width=16, motion_layers=1,
                          kernel=3)
    logs = []
    result = run_protocol(g1, clips, segs, toy_embed, real_motion_generator(clips, segs, 10.0),
                          cfg, enc=small, windows=windows,
                          train=TrainConfig(steps=20, batch_size=8, log_every=10),
                          log=logs.append)
    json.dumps(result, allow_nan=False)
    test_clips = result["data"]["test_clips"]
    assert len(test_clips) == 3 and result["data"]["queries"] == 6
    assert result["data"]["generated"] == 12
    r = result["retrieval"]
    assert r["generated"]["chance"] == r["real_matched"]["chance"]  # same gallery composition
    assert r["generated"]["chance"]["R@1"] == pytest.approx(1 - 10 / 12)  # 2 of 12 positives
    for block in r.values():
        assert all(0.0 <= v <= 1.0 for v in block["recall"].values())
    assert result["multimodality"] is not None and result["fid"]["value"] >= 0.0
    # Built-in clips keep the stance foot planted: almost no skating, real or "generated".
    assert result["physics"]["generated"]["skate_speed"] < 0.05
    assert result["data"]["real_windows"] == len(
        segment_windows(g1, clips, [as_segment(s) for s in segs if s[0] in test_clips], windows))


def test_protocol_refuses_an_evaluator_trained_on_held_out_clips(g1):
    from ghost_jax.motion.builtin import builtin_clips

    clips = builtin_clips(g1, fps=10.0)[:4]
    segs = [(c.name, 0.0, c.duration, (f"move {c.name}",), (f"do {c.name}",)) for c in clips]
    f = 6 * len(g1.tracked_bodies) + 5
    ev = TextMotionEvaluator(None, jnp.zeros(f), jnp.ones(f), EncoderConfig(),
                             WindowConfig(fps=10.0, window_s=1.0), tuple(c.name for c in clips))
    with pytest.raises(ValueError, match="trained on held-out clips"):
        run_protocol(g1, clips, segs, toy_embed, real_motion_generator(clips, segs, 10.0),
                     ProtocolConfig(num_folds=2), evaluator=ev, log=lambda s: None)
