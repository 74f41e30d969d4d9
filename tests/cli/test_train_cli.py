"""``ghost-jax train teacher`` flags reach the run configuration they name."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import tyro

from ghost_jax.cli.train import TrainTeacher, run_config


def _cmd(*flags: str) -> TrainTeacher:
    return tyro.cli(TrainTeacher, args=["--out", "runs/x", "--network", "mlp", *flags])


def test_ppo_and_policy_flags_reach_the_teacher_config():
    cfg = run_config(_cmd("--num-envs", "8", "--init-std", "0.5", "--num-epochs", "3",
                          "--num-minibatches", "2"))
    t = cfg.teacher
    assert (t.num_envs, t.num_epochs, t.num_minibatches) == (8, 3, 2)
    assert math.isclose(t.network.init_log_std, math.log(0.5))
    assert t.network.kind == "mlp"


def test_defaults_are_the_method_cards():
    t = run_config(_cmd("--num-envs", "8")).teacher
    assert (t.num_epochs, t.num_minibatches, t.network.init_log_std) == (5, 4, 0.0)
    assert run_config(_cmd("--num-envs", "2")).teacher.num_minibatches == 1  # < 4 envs


@pytest.mark.parametrize("field, value", [("init_std", 0.0), ("init_std", -1.0),
                                          ("num_epochs", 0), ("num_minibatches", 0)])
def test_bad_values_are_refused(field, value):
    with pytest.raises(ValueError, match=r"--init-std must be > 0"):
        run_config(TrainTeacher(out=Path("runs/x"), network="mlp", **{field: value}))
