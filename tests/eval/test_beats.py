"""Beat metrics: kinetic speed, kinematic beats of a known motion, BAS on hand examples."""

from __future__ import annotations

import numpy as np
import pytest

from ghost_jax.eval.beats import BeatError, beat_alignment_score, kinetic_speed, motion_beats


def _swing(period: float, seconds: float, fps: float) -> np.ndarray:
    """(T, 2, 3) two keypoints swinging x = sin(2 pi t / P): speed minima at P/4 + k P/2."""
    t = np.arange(int(seconds * fps)) / fps
    x = np.sin(2 * np.pi * t / period)
    p = np.zeros((len(t), 2, 3))
    p[:, 0, 0], p[:, 1, 1] = x, 0.5 * x
    return p


def test_kinetic_speed_of_constant_velocity_is_that_speed():
    fps = 50.0
    p = np.zeros((20, 3, 3))
    p[:, :, 0] = np.arange(20)[:, None] * 0.02  # 0.02 m per frame = 1 m/s, every keypoint
    np.testing.assert_allclose(kinetic_speed(p, fps, smooth_s=0.0), np.ones(19), rtol=1e-12)
    np.testing.assert_allclose(kinetic_speed(p, fps), np.ones(19), rtol=1e-9)


def test_motion_beats_of_a_swing_are_its_turning_points():
    fps, period = 50.0, 1.0
    beats = motion_beats(_swing(period, 6.0, fps), fps)
    expected = np.arange(period / 4, 6.0 - 0.1, period / 2)
    assert len(beats) == len(expected)
    # speed entry t sits between frames t and t+1: within one frame of the turning points
    np.testing.assert_allclose(beats, expected, atol=1.0 / fps)


def test_motion_beats_min_interval_drops_close_minima():
    fps = 50.0
    beats = motion_beats(_swing(0.4, 4.0, fps), fps, min_interval_s=0.3)
    assert np.all(np.diff(beats) >= 0.3)


def test_bas_hand_examples():
    s = 0.05
    # music [1.0, 2.0], motion [1.05, 3.0]: exp(-0.05^2 / (2 * 0.05^2)) = e^-0.5 for the first
    # beat; the second's nearest partner is 0.95 s away: exp(-180.5) ~ 0.
    assert beat_alignment_score([1.0, 2.0], [1.05, 3.0], s) == pytest.approx(np.exp(-0.5) / 2)
    # music [1.0], motion [1.0, 1.1]: over music 1; over motion (1 + e^-2) / 2.
    assert beat_alignment_score([1.0], [1.0, 1.1], s) == pytest.approx(1.0)
    assert beat_alignment_score([1.0], [1.0, 1.1], s, over="motion") == pytest.approx(
        (1 + np.exp(-2.0)) / 2)
    assert beat_alignment_score([1.0], [], s) == 0.0


def test_beat_errors():
    with pytest.raises(BeatError, match="no music beats"):
        beat_alignment_score([], [1.0])
    with pytest.raises(BeatError, match="sigma"):
        beat_alignment_score([1.0], [1.0], sigma_s=0.0)
    with pytest.raises(BeatError, match="non-finite"):
        beat_alignment_score([np.nan], [1.0])
    with pytest.raises(BeatError, match=r"\(T >= 3, K, 3\)"):
        motion_beats(np.zeros((10, 3)), 50.0)
    bad = _swing(1.0, 1.0, 50.0)
    bad[3, 0, 0] = np.inf
    with pytest.raises(BeatError, match="non-finite"):
        motion_beats(bad, 50.0)
