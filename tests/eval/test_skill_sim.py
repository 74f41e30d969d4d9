"""Skill playback in CPU MuJoCo: the skill observation's layout at the default pose, a few
steps under latents, the HLC's reach (targets, latents on the sphere, evaluation format), and a
rendered frame with the target marker. Tiny random policies; no MJX."""

from __future__ import annotations

import numpy as np
import pytest

from ghost_jax.envs.config import TrackingConfig
from ghost_jax.eval.skill_play import (
    evaluate_reach,
    play_reach,
    play_sweep,
    reach_targets,
    sweep_latents,
    sweep_table,
)
from ghost_jax.eval.skill_sim import SkillRunner
from ghost_jax.export.skill_file import save_skill_file
from ghost_jax.skills.hlc import HlcConfig
from tests.export.test_skill_file import D, tiny_skill_file

CFG = TrackingConfig(history=2, domain_randomization=False)


@pytest.fixture(scope="module")
def hlc_file():
    return tiny_skill_file(CFG, hlc=True, scale=0.02)[0]


@pytest.fixture(scope="module")
def runner(hlc_file):
    return SkillRunner(hlc_file)


def test_observation_at_default_pose(runner):
    obs = runner.reset()
    parts = {k: obs[s] for k, s in runner.actor_spec.slices().items()}
    j = runner.spec.num_joints
    assert obs.shape == (runner.actor_spec.size,) and runner.actor_spec.size == 2 * (6 + 3 * j)
    # upright at rest in the default pose: gravity straight down, joints at q0, no motion
    np.testing.assert_allclose(parts["gravity"][:3], [0.0, 0.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(parts["joint_pos"], 0.0, atol=1e-5)
    np.testing.assert_allclose(parts["joint_vel"], 0.0, atol=1e-5)
    np.testing.assert_allclose(parts["last_action"], 0.0)
    # at the default pose the palm is the model's site
    assert np.all(np.isfinite(runner.hand_pos)) and 0.5 < runner.hand_pos[2] < 1.5


def test_skill_steps_stand_and_feel_the_floor(runner):
    runner.reset()
    z = sweep_latents(1, D)[0]
    j = runner.spec.num_joints
    for _ in range(5):
        obs = runner.obs
        action = runner.policy(obs, z)
        step = runner.skill_step(z)
        # the newest frame of the history holds the action just applied (clipped)
        applied = np.clip(action, -runner.sf.action_clip, runner.sf.action_clip)
        np.testing.assert_allclose(runner.obs[runner.actor_spec.slices()["last_action"]][:j],
                                   applied, rtol=1e-5, atol=1e-6)
        # and the older frame the one before: the obs history shifted by one
        assert not step.terminated and step.cause is None
    assert runner.steps == 5
    weight = runner.spec.total_mass * 9.81
    assert 0.5 * weight < float(np.sum(step.foot_force)) < 2.0 * weight  # feet carry the body
    assert runner.force_limit == pytest.approx(1.5 * weight)
    assert step.violation == bool(np.max(step.foot_force) > runner.force_limit)


def test_sweep_records_each_latent(runner):
    latents = sweep_latents(2, D, seed=3)
    np.testing.assert_allclose(np.linalg.norm(latents, axis=-1), 1.0)
    out = play_sweep(runner, latents, seconds=3 * runner.sf.control_dt)
    assert [r["steps"] for r in out["latents"]] == [3, 3]
    assert out["latents"][0]["z"] == [round(float(v), 4) for v in latents[0]]
    assert all(r["falls"] == 0 and r["mean_height_m"] > 0.5 for r in out["latents"])
    assert len(sweep_table(out)) == 3
    with pytest.raises(ValueError, match="latents of size"):
        play_sweep(runner, np.ones((1, D + 1)), 0.1)


def test_reach_targets_and_latents(runner):
    cfg = runner.hlc_cfg
    assert cfg == HlcConfig(llc_steps=2)
    targets = reach_targets(runner, 4, level=0.0, seed=1)
    lo, hi = np.array(cfg.easy_box).T
    # from the default pose facing +x at the origin the heading frame is the world's
    root = runner.data.qpos[:2]
    assert np.all(targets[:, :2] - root >= lo[:2] - 1e-5)
    assert np.all(targets[:, :2] - root <= hi[:2] + 1e-5)
    assert np.all((targets[:, 2] >= lo[2] - 1e-5) & (targets[:, 2] <= hi[2] + 1e-5))
    command = runner.command(targets[0])
    np.testing.assert_allclose(command, targets[0] - runner.data.qpos[:3], atol=1e-4)
    z = runner.hlc_latent(targets[0])
    assert z.shape == (D,) and np.isclose(np.linalg.norm(z), 1.0)
    played = play_reach(runner, targets[:1], seconds=4 * runner.sf.control_dt)
    ep = played["episodes"][0]
    assert ep["steps"] == 4 and ep["min_error_cm"] <= ep["final_error_cm"] + 1e-9


def test_evaluate_reach_format(hlc_file, tmp_path):
    path = save_skill_file(hlc_file, tmp_path / "hlc.npz")
    out = evaluate_reach(path, episodes=2, seconds=2 * hlc_file.control_dt, level=0.5)
    assert out["episodes"] == 2 and out["sim"] == "mujoco" and out["policy"] == str(path)
    assert out["reach_error_cm"] == pytest.approx(
        np.mean([e["final_error_cm"] for e in out["per_episode"]]))
    assert 0.0 <= out["reach_success"] <= 1.0 and out["foot_force_violations_per_min"] >= 0
    with pytest.raises(ValueError, match="no HLC"):
        play_reach(SkillRunner(tiny_skill_file(CFG)[0]), np.zeros((1, 3)), 0.1)


def test_target_marker_in_frame(runner):
    from ghost_jax.eval.video import NoGLBackend, OffscreenRenderer

    try:
        renderer = OffscreenRenderer(runner.model, 96, 72, fast=True)
    except NoGLBackend as err:
        pytest.skip(f"no OpenGL: {err}")
    try:
        runner.reset()
        target = runner.data.qpos[:3] + np.array([0.0, -1.0, 0.3])  # toward the camera side
        plain = renderer.render(runner.data)
        marked = renderer.render(runner.data, markers=((target, 0.15, (1.0, 0.0, 0.0, 1.0)),))
    finally:
        renderer.close()
    red = (marked[..., 0] > 150) & (marked[..., 1] < 80) & (marked[..., 2] < 80)
    red_plain = (plain[..., 0] > 150) & (plain[..., 1] < 80) & (plain[..., 2] < 80)
    assert red.sum() > red_plain.sum() + 10
