"""The skill trainer and its run loop on the point probe: CaT, the learner's steps, resume.

One tiny run (2 updates of 1 iteration, 4 envs x 4 steps) trains into a temporary run
directory; its resume compiles the same program (XLA's persistent cache serves it).
"""

from __future__ import annotations

import csv
import dataclasses
import json

import jax
import numpy as np
import pytest

from ghost_jax.skills.drail import DrailConfig
from ghost_jax.skills.encoder import EncoderConfig
from ghost_jax.skills.policy import SkillNetworkConfig
from ghost_jax.skills.run import SkillRunConfig, run_config_from_dict, train_skills
from ghost_jax.skills.train import SkillTrainConfig, reward_smoothness
from ghost_jax.skills.update import SkillRewardConfig, SkillUpdateConfig
from ghost_jax.testing.skill_probe import SkillProbeEnv

pytestmark = pytest.mark.heavy(seconds=30)  # 20 s setup, 2-core dev CPU, suite run

N, T = 4, 4


def _config(total_updates: int) -> SkillRunConfig:
    train = SkillTrainConfig(
        num_envs=N, rollout_steps=T, num_epochs=1, num_minibatches=2, iterations_per_update=1,
        # σ = 1: the probe's "foot force" body_weight·(1 + |a|) often passes 1.5x body weight
        network=SkillNetworkConfig(latent_size=3, style_hidden=(8,), actor_hidden=(8,),
                                   critic_hidden=(8,), init_log_std=0.0),
        drail=DrailConfig(hidden=(8, 8), num_steps=10, reward_draws=2),
        encoder=EncoderConfig(hidden=(8,), latent_size=3),
        # p_max = 0.1·min(steps / 1, 1): 0 in the first iteration, 0.1 from the second
        reward=SkillRewardConfig(p_ramp_steps=1.0),
        update=SkillUpdateConfig(replay_capacity=64, replay_keep_prob=1.0),
        disc_batch=8, cat=True)
    return SkillRunConfig(train=train, total_steps=total_updates * N * T, checkpoint_every=1)


def _rows(run_dir) -> list[dict]:
    with (run_dir / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("skills") / "run"
    state = train_skills(_config(2), run_dir, log=lambda s: None, env=SkillProbeEnv())
    return run_dir, state


def test_run_directory_and_learner_steps(run):
    run_dir, state = run
    config = json.loads((run_dir / "config.json").read_text())
    assert config["kind"] == "skills"
    assert run_config_from_dict(config) == _config(2)
    assert int(state.iteration) == 2
    # one discriminator + encoder step per PPO minibatch: 2 iterations x 1 epoch x 2
    assert int(state.learner.step) == 4
    assert int(state.ppo.step) == 4
    # keep probability 1: both rollouts (2 x 16 transitions) entered the replay
    assert int(state.learner.replay.count) == 32
    rows = _rows(run_dir)
    assert [int(float(r["iteration"])) for r in rows] == [1, 2]
    for key in ("reward/disc", "reward/enc", "disc/loss", "enc/encoder_loss",
                "ppo/diversity_loss", "skills/action_diversity", "reward/disc_smoothness"):
        assert all(np.isfinite(float(r[key])) for r in rows), key


def test_cat_terminates_only_after_the_ramp_starts(run):
    rows = _rows(run[0])
    violations = [float(r["env/foot_force/violation"]) for r in rows]
    delta = [float(r["cat/mean_delta"]) for r in rows]
    assert violations[1] > 0.0
    assert delta[0] == 0.0  # p_max = 0 at iteration 0
    # hard constraint: δ = p_max = 0.1 exactly where a foot is over the limit
    assert delta[1] == pytest.approx(0.1 * violations[1], rel=1e-5)


def test_resume_continues_and_a_second_run_is_refused(run, tmp_path):
    run_dir, _state = run
    with pytest.raises(ValueError, match="--resume"):
        train_skills(_config(2), run_dir, log=lambda s: None, env=SkillProbeEnv())
    resumed = train_skills(_config(3), run_dir, resume=True, log=lambda s: None,
                           env=SkillProbeEnv())
    assert int(resumed.iteration) == 3
    assert [int(float(r["iteration"])) for r in _rows(run_dir)] == [1, 2, 3]
    assert int(resumed.learner.step) == 6


def test_reward_smoothness_skips_episode_boundaries():
    reward = jax.numpy.array([[0.0], [1.0], [5.0], [5.5]])
    done = jax.numpy.array([[0.0], [1.0], [0.0], [0.0]])
    # pairs (0,1): |1|, (1,2) crosses a reset (done at t=1): skipped, (2,3): 0.5
    assert float(reward_smoothness(reward, done)) == pytest.approx(0.75)


def test_latent_sizes_must_agree():
    from ghost_jax.skills.train import SkillTrainConfigError

    with pytest.raises(SkillTrainConfigError, match="latent"):
        dataclasses.replace(_config(1).train, encoder=EncoderConfig(latent_size=5))
