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


@pytest.mark.parametrize("flags, words", [
    (["--num-envs", "0"], "num_envs = 0"), (["--checkpoint-every", "0"], "checkpoint_every = 0"),
    (["--rollout-steps", "-1"], "rollout_steps = -1"), (["--devices", "64"], "--devices 64"),
])
def test_bad_sizes_end_in_one_line_before_anything_is_written(tmp_path, capsys, flags, words):
    from ghost_jax.cli.main import main

    out = tmp_path / "run"
    assert main(["train", "teacher", "--out", str(out), "--network", "mlp", *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("flags, words", [
    (["teacher", "--hyper", "ppo.lrr=1"], "unknown setting 'ppo.lrr'; ppo has: clip_eps"),
    (["teacher", "--hyper", "task.randomization.friction=[1]"], "expected a list of 2 numbers"),
    (["sweep", "--grid", "ppo.lr=1e-3"], "expected KEY=[V1,V2,...]"),
    (["sweep", "--grid", "ppo.lr=[1e-3]", "--resume"], "--resume: not for sweeps"),
    (["sweep", "--grid", "sampler.horizon=[2,4]"], "differs from member 0 in a static setting"),
    (["sweep", "--grid", "ppo.lr=[1e-3]", "--seeds", "0"], "--seeds must be >= 1"),
    (["sweep", "--grid", "ppo.lr=[1e-3]", "--num-envs", "0"], "num_envs = 0"),
])
def test_bad_hyperparameters_and_grids_end_in_one_line(tmp_path, capsys, flags, words):
    from ghost_jax.cli.main import main

    out = tmp_path / "run"
    kind, *rest = flags
    assert main(["train", kind, "--out", str(out), "--network", "mlp", *rest]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err and err.count("\n") == 1
    assert not out.exists()


def test_hyper_flags_reach_the_run_config():
    cfg = run_config(_cmd("--hyper", "ppo.entropy_coef=0.01", "task.reward.joint_pos_sigma=0.4"))
    assert cfg.hyper.ppo.entropy_coef == 0.01 and cfg.hyper.task.reward.joint_pos_sigma == 0.4


@pytest.mark.parametrize("raised, code, words", [
    ("nonfinite", 1, "error: parameters became non-finite at update 3"),
    ("interrupt", 130, "interrupted"),
])
def test_stopped_training_ends_in_one_line(tmp_path, capsys, monkeypatch, raised, code, words):
    from ghost_jax.cli.main import main
    from ghost_jax.runs import NonFiniteParams
    from ghost_jax.teacher import loop

    def stop(*args, **kwargs):
        if raised == "nonfinite":
            raise NonFiniteParams("parameters became non-finite at update 3; newest checkpoint "
                                  "kept")
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "train", stop)
    assert main(["train", "teacher", "--out", str(tmp_path / "r"), "--network", "mlp"]) == code
    err = capsys.readouterr().err
    assert err.startswith(words) and err.count("\n") == 1
