"""``train skills`` / ``train hlc`` flags to run configs, and their config.json round trip."""

from __future__ import annotations

import json

import pytest
import tyro

from ghost_jax.cli.skills import (
    TrainHlc,
    TrainSkills,
    hlc_run_config,
    run_train_hlc,
    skill_run_config,
)
from ghost_jax.skills import hlc_run, run


def test_skill_flags_reach_the_config():
    cmd = tyro.cli(TrainSkills, args=["--out", "r", "--discriminator", "gan", "--no-cat",
                                      "--latent-size", "5", "--num-envs", "8",
                                      "--rollout-steps", "4", "--num-minibatches", "2",
                                      "--hyper", "ppo.lr=1e-4"])
    cfg = skill_run_config(cmd)
    assert cfg.train.discriminator == "gan" and not cfg.train.cat
    assert cfg.train.network.latent_size == cfg.train.encoder.latent_size == 5
    assert cfg.skill_env.latent_size == 5
    assert float(cfg.hyper.ppo.lr) == pytest.approx(1e-4)
    back = run.run_config_from_dict(json.loads(json.dumps(run.run_config_to_dict(cfg))))
    assert back == cfg


def test_skill_sizes_that_do_not_split_are_refused():
    cmd = tyro.cli(TrainSkills, args=["--out", "r", "--num-envs", "3", "--rollout-steps", "3",
                                      "--num-minibatches", "2"])
    with pytest.raises(ValueError, match="minibatches"):
        skill_run_config(cmd)


def test_hlc_flags_and_round_trip():
    cmd = tyro.cli(TrainHlc, args=["--out", "h", "--skills", "s", "--task", "heading", "--cat",
                                   "--hidden", "64", "32"])
    cfg = hlc_run_config(cmd)
    assert cfg.hlc.task == "heading" and cfg.teacher.cat
    assert cfg.teacher.network.actor_hidden == (64, 32)
    assert cfg.hyper.cat_p_final == (0.1, 0.0, 0.0)  # the foot-force column only
    back = hlc_run.run_config_from_dict(json.loads(json.dumps(hlc_run.run_config_to_dict(cfg))))
    assert back == cfg


def test_hlc_needs_a_skill_run(tmp_path):
    cmd = tyro.cli(TrainHlc, args=["--out", str(tmp_path / "h"), "--skills",
                                   str(tmp_path / "missing")])
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        run_train_hlc(cmd)
    assert not (tmp_path / "h").exists()
