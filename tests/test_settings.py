"""Settings to and from config.json dicts, and KEY=VALUE overrides with clear errors."""

from __future__ import annotations

import dataclasses
import json

import pytest

from ghost_jax import settings
from ghost_jax.teacher.train import TeacherHyper


def test_overrides_reach_nested_leaves_and_round_trip():
    h = settings.with_overrides(TeacherHyper(), [
        "ppo.lr=3e-4", "ppo.gamma=1", "task.reward.body_pos_sigma=0.25",
        "task.randomization.friction=[0.5, 1.2]", "task.obs_noise.joint_vel=0.1",
        "sampler.horizon=3", "sampler.relative_floor=true",
    ])
    assert h.ppo.lr == 3e-4 and isinstance(h.ppo.gamma, float) and h.ppo.gamma == 1.0
    assert h.task.reward.body_pos_sigma == 0.25
    assert h.task.randomization.friction == (0.5, 1.2)
    assert h.task.obs_noise["joint_vel"] == 0.1 and h.task.obs_noise["gravity"] == 0.05
    assert h.sampler.horizon == 3 and h.sampler.relative_floor is True
    # untouched settings keep their defaults; the dict form rebuilds the same hyperparameters
    assert h.ppo.clip_eps == TeacherHyper().ppo.clip_eps
    saved = json.loads(json.dumps(dataclasses.asdict(h)))  # as config.json holds it
    assert settings.from_dict(TeacherHyper(), saved) == h


@pytest.mark.parametrize(("pair", "words"), [
    ("ppo.lrr=1", "unknown setting 'ppo.lrr'; ppo has: clip_eps"),
    ("task.obs_noise.foo=1", "unknown setting 'task.obs_noise.foo'"),
    ("ppo.lr=abc", "not JSON"),
    ("ppo.lr", "not KEY=VALUE"),
    ("ppo.lr=true", "ppo.lr: expected float"),
    ("ppo.lr=NaN", "ppo.lr: expected a finite number"),
    ("task.randomization.friction=[1]", "expected a list of 2 numbers"),
    ("sampler.horizon=2.5", "sampler.horizon: expected an integer"),
    ("ppo=1", "ppo: expected a mapping of clip_eps"),
])
def test_bad_overrides_name_the_key(pair, words):
    with pytest.raises(ValueError) as err:
        settings.with_overrides(TeacherHyper(), [pair])
    assert words in str(err.value)
