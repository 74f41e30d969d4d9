"""Dance scores: physical foot sliding by hand, BAS beside the kinematic skating on a motion
whose speed minima are known, and the recorder reading a MuJoCo state."""

from __future__ import annotations

import types

import numpy as np
import pytest

from ghost_jax.eval.dance import DanceRecorder, alive_steps, contact_sliding, dance_scores
from ghost_jax.eval.text_motion.metrics import MetricInputError


def test_contact_sliding_by_hand():
    fps = 50.0
    feet = np.zeros((3, 2, 3))
    feet[:, 0, 0] = [0.0, 0.01, 0.03]  # foot 0 slides 0.5 then 1.0 m/s
    force = np.array([[30.0, 30.0], [30.0, 5.0], [30.0, 30.0]])  # foot 1 lifts at t = 1
    got = contact_sliding(feet, force, fps)
    assert got["contact_share"] == pytest.approx(0.5)  # 2 of the 4 foot-steps
    assert got["slide_speed"] == pytest.approx(0.75)
    assert got["slide_ratio"] == pytest.approx(1.0)
    still = contact_sliding(np.zeros((3, 2, 3)), force, fps)
    assert still["slide_speed"] == 0.0 and still["slide_ratio"] == 0.0
    air = contact_sliding(feet, np.zeros((3, 2)), fps)
    assert air["contact_share"] == 0.0 and np.isnan(air["slide_speed"])
    with pytest.raises(MetricInputError, match="expected"):
        contact_sliding(feet, force[:, :1], fps)
    with pytest.raises(MetricInputError, match="non-finite"):
        contact_sliding(feet, np.full((3, 2), np.nan), fps)


def _pulsing(period: float = 0.5, seconds: float = 3.0, fps: float = 50.0) -> np.ndarray:
    """(T, 1, 3) a point whose speed 1 − cos(2π(t − ½/fps) / period) stops half a frame after
    every multiple of period: the kinetic speed between frames t and t+1 (the speed at
    t + ½ frame) is then smallest at exactly the frames of the multiples."""
    t = np.arange(round(seconds * fps) + 1) / fps
    x = t - period / (2 * np.pi) * np.sin(2 * np.pi * (t - 0.5 / fps) / period)
    return np.stack([x, np.zeros_like(t), np.ones_like(t)], axis=-1)[:, None]


def test_bas_beside_skating_on_a_known_motion():
    fps = 50.0
    body = _pulsing()
    feet = np.tile(np.array([[0.0, 0.1, 0.02], [0.0, -0.1, 0.02]]), (body.shape[0], 1, 1))
    on_beat = np.arange(0.5, 2.6, 0.5)
    s = dance_scores(body, feet, fps, on_beat)
    assert s["motion_beats"] == 5 and s["music_beats"] == 5
    assert s["bas"] == pytest.approx(1.0) and s["bas_over_motion"] == pytest.approx(1.0)
    late = dance_scores(body, feet, fps, on_beat + 0.05)["bas"]  # one σ late: exp(-1/2)
    assert late == pytest.approx(np.exp(-0.5), abs=1e-6)
    off = dance_scores(body, feet, fps, on_beat + 0.25)["bas"]
    assert off < 1e-3
    assert s["kinematic_skate_speed"] == 0.0 and s["kinematic_contact_share"] == 1.0
    assert "slide_speed" not in s
    forced = dance_scores(body, feet, fps, on_beat, foot_force=np.full(feet.shape[:2], 50.0))
    assert forced["slide_speed"] == 0.0 and forced["contact_share"] == 1.0


def test_recorder_reads_the_simulator_state():
    import mujoco

    from ghost_jax.envs.physics import contact_summary, physics_ids, tracking_model
    from ghost_jax.robots import load_robot

    spec = load_robot("g1")
    model = tracking_model(spec)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for _ in range(5):  # let the robot drop onto the floor
        mujoco.mj_step(model, data)
    runner = types.SimpleNamespace(spec=spec, data=data, ids=physics_ids(spec, model))
    rec = DanceRecorder()
    rec(runner)
    rec(runner)
    arrays = rec.arrays()
    assert arrays["body_pos"].shape == (2, len(spec.tracked_bodies), 3)
    assert arrays["feet_pos"].shape == (2, 2, 3) and arrays["foot_force"].shape == (2, 2)
    np.testing.assert_array_equal(arrays["feet_pos"][0], data.site_xpos[spec.feet_site_ids])
    np.testing.assert_allclose(arrays["foot_force"][1],
                               np.asarray(contact_summary(runner.ids, data)[0]))
    assert alive_steps({"termination": np.array([0.0, 0.0, 1.0, 1.0])}) == 3
    assert alive_steps({"termination": np.zeros(4)}) == 4
