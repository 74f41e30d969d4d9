"""Teacher loop end to end on the CPU: train, interrupt, resume; checkpoints and logs."""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import os
import signal

import chex
import jax
import numpy as np
import pytest

from ghost_jax.teacher import loop

pytestmark = pytest.mark.heavy(seconds=410)  # CPU s alone, 2-core dev CPU, cold cache


def _cfg(base: loop.RunConfig, total_steps: int, max_minutes: float | None,
         eval_every: int | None = None) -> loop.RunConfig:
    """``base`` (conftest's ``tiny_teacher_run``) with a step and time budget."""
    return dataclasses.replace(base, total_steps=total_steps, checkpoint_every=1,
                               max_minutes=max_minutes, eval_every=eval_every)


def test_train_interrupt_resume(tmp_path, monkeypatch, tiny_teacher_run, teacher_builds):
    """On two short clips (20 and 30 frames): each evaluation plays them to their ends."""
    run = tmp_path / "run"
    cfg = functools.partial(_cfg, tiny_teacher_run)

    # A zero-minute budget stops after the first update, as an interrupted run would.
    first = loop.train(cfg(total_steps=48, max_minutes=0.0, eval_every=3), run)
    assert int(first.iteration) == 1
    assert json.loads((run / "eval.json").read_text())["iteration"] == 1  # evaluated at the stop
    saved = json.loads((run / "config.json").read_text())
    assert saved["teacher"]["num_envs"] == 4
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["1"]

    # Training into it again without --resume would mix two runs: refused, nothing touched.
    with pytest.raises(ValueError, match="already holds a teacher run: pass --resume"):
        loop.train(cfg(total_steps=48, max_minutes=None), run)
    assert json.loads((run / "config.json").read_text()) == saved
    # A resume restores exactly what was saved: parameters, optimiser state, normalisers,
    # sampler, CaT state, key (a call with no update left returns the restored state as is,
    # where a fresh init of the same seed is one update behind).
    first_tree = jax.tree.map(np.asarray, loop.checkpoint_tree(first))
    again = loop.train(cfg(total_steps=16, max_minutes=None), run, resume=True,
                       log=lambda _: None)
    chex.assert_trees_all_equal(jax.tree.map(np.asarray, loop.checkpoint_tree(again)),
                                first_tree)
    # A row logged by an update whose checkpoint was lost (the process was killed between the
    # two): the resume drops it instead of logging iteration 2 twice.
    with (run / "metrics.csv").open() as f:
        header = next(csv.reader(f))
    with (run / "metrics.csv").open("a", newline="") as f:
        csv.DictWriter(f, header).writerow({k: 2 if k == "iteration" else 1e6 for k in header})

    # Ctrl-C (a real SIGINT) during update 3: the loop finishes and saves it, then stops with
    # KeyboardInterrupt.
    def interrupt_at_3(self, metrics, **kw):
        if kw["iteration"] == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return log_update(self, metrics, **kw)

    log_update = loop.RunLog.log_update
    monkeypatch.setattr(loop.RunLog, "log_update", interrupt_at_3)
    notes = []
    with pytest.raises(KeyboardInterrupt):
        loop.train(cfg(total_steps=64, max_minutes=None, eval_every=2), run, resume=True,
                   log=notes.append)
    monkeypatch.undo()
    assert "interrupted: checkpoint 3 saved; continue with --resume" in notes
    assert "3" in {p.name for p in (run / "checkpoints").iterdir()}

    notes = []
    resumed = loop.train(dataclasses.replace(cfg(total_steps=64, max_minutes=None,
                                                 eval_every=2), seed=5),
                         run, resume=True, log=notes.append)
    assert "resumed from iteration 3" in notes
    assert any(n.startswith("note: --resume continues with the run's config.json") and
               "seed: run 0, given 5" in n for n in notes)
    assert json.loads((run / "config.json").read_text())["seed"] == 0
    assert int(resumed.iteration) == 4  # 64 steps / 16 per iteration, continued from 3
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["iteration"])) for r in rows] == [1, 2, 3, 4]
    # wall_s restarts with each call (the budget's clock); run_wall_s adds the earlier calls'.
    wall = np.array([float(r["wall_s"]) for r in rows])
    run_wall = np.array([float(r["run_wall_s"]) for r in rows])
    assert run_wall[0] == wall[0]  # rows 1 | 2, 3 | 4 come from three calls
    np.testing.assert_allclose(run_wall[1:3], wall[0] + wall[1:3], rtol=1e-9)
    np.testing.assert_allclose(run_wall[3], run_wall[2] + wall[3], rtol=1e-9)
    assert np.all(np.diff(run_wall) > 0)
    # Evaluated at the first call's stop, then every 2 updates and after the last: success vs
    # wall-clock in the training rows, NaN where not evaluated.
    evaluated = [np.isfinite(float(r["eval/success"])) for r in rows]
    assert evaluated == [True, True, False, True]
    final = json.loads((run / "eval.json").read_text())
    assert final["iteration"] == 4 and final["env_steps"] == 64
    np.testing.assert_allclose(float(rows[-1]["eval/e_mpkpe"]), final["overall"]["e_mpkpe"],
                               rtol=1e-6)
    # One compiled evaluator, two evaluations: it reads the parameters it is given.
    assert float(rows[1]["eval/e_mpjpe"]) != float(rows[3]["eval/e_mpjpe"])
    assert {"2", "3", "4"} <= {p.name for p in (run / "checkpoints").iterdir()}
    # What the last call saved loads back equal, into a template of shapes only (load_run).
    _, _, loaded, _ = loop.load_run(run)
    chex.assert_trees_all_equal(jax.tree.map(np.asarray, loop.checkpoint_tree(loaded)),
                                jax.tree.map(np.asarray, loop.checkpoint_tree(resumed)))


def test_sweep_members_are_runs(tmp_path, tiny_teacher_run, teacher_builds):
    """A 2-member sweep (one vmapped program) writes two teacher runs that resume as runs."""
    from ghost_jax.teacher.sweep import run_sweep

    cfg = _cfg(tiny_teacher_run, 16, None)  # one update of one 16-step iteration
    record = run_sweep(cfg, {"ppo.lr": [1e-3, 3e-4]}, seeds=1, out=tmp_path / "sweep",
                       log=lambda _: None)
    assert json.loads((tmp_path / "sweep" / "sweep.json").read_text()) == json.loads(
        json.dumps(record))
    members = record["members"]
    assert [m["overrides"] for m in members] == [{"ppo.lr": 1e-3}, {"ppo.lr": 3e-4}]
    assert all(m["diverged_at"] is None and m["final"]["iteration"] == 1 for m in members)
    assert record["env_steps_per_member"] == 16
    run = tmp_path / "sweep" / members[1]["run_dir"]
    assert json.loads((run / "config.json").read_text())["hyper"]["ppo"]["lr"] == 3e-4
    assert json.loads((run / "eval.json").read_text())["overall"] == members[1]["eval"]
    # the member is an ordinary run: its checkpoint loads, and training resumes from it
    member_cfg, _, state, _ = loop.load_run(run)
    assert member_cfg.hyper.ppo.lr == 3e-4 and int(state.iteration) == 1
    notes = []
    resumed = loop.train(dataclasses.replace(member_cfg, total_steps=32), run, resume=True,
                         log=notes.append)
    assert "resumed from iteration 1" in notes and int(resumed.iteration) == 2
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["iteration"])) for r in rows] == [1, 2]
    with pytest.raises(ValueError, match="not empty"):  # checked before anything compiles
        run_sweep(cfg, {"ppo.lr": [1e-3]}, seeds=1, out=tmp_path / "sweep")


def test_run_config_round_trips(tiny_teacher_run):
    cfg = _cfg(tiny_teacher_run, 100, 2.5)
    again = loop.run_config_from_dict(json.loads(json.dumps(loop.run_config_to_dict(cfg))))
    assert again == cfg
    # traced hyperparameters ride along in config.json; a config.json from before they were
    # saved (no "hyper") loads with the defaults
    from ghost_jax import settings

    tuned = dataclasses.replace(cfg, hyper=settings.with_overrides(
        cfg.hyper, ["ppo.lr=3e-4", "task.termination.body_pos_error=0.4"]))
    saved = json.loads(json.dumps(loop.run_config_to_dict(tuned)))
    assert saved["hyper"]["task"]["termination"]["body_pos_error"] == 0.4
    assert loop.run_config_from_dict(saved) == tuned
    del saved["hyper"]
    assert loop.run_config_from_dict(saved) == cfg


def test_checkpoints_of_the_older_layout_load(tmp_path):
    """Checkpoints written before 2026-12-20 also hold the env's parameters (flat reward,
    termination, ... groups): a resume or an eval reads the parts the run keeps now."""
    import chex
    import jax
    import jax.numpy as jnp
    import orbax.checkpoint as ocp

    from ghost_jax.teacher.train import TeacherHyper, make_train
    from ghost_jax.testing import ProbeEnv, probe_teacher_config

    env = ProbeEnv.create(jnp.array([0.1]))
    teacher = make_train(probe_teacher_config(), env)
    state = jax.jit(teacher.init)(jax.random.PRNGKey(0), TeacherHyper(), env)
    old = {**loop.checkpoint_tree(state.replace(iteration=jnp.int32(7))),
           "env_params": {"start_clip_probs": jnp.ones(1), "start_bin_probs": jnp.ones((1, 1)),
                          "reward": {"body_pos_sigma": jnp.float32(0.3)}}}
    ckpt = (tmp_path / "checkpoints").resolve()
    with ocp.CheckpointManager(ckpt) as mgr:
        mgr.save(7, args=ocp.args.StandardSave(old))
        mgr.wait_until_finished()
    restored = loop.restore_latest(ckpt, state)
    assert int(restored.iteration) == 7
    chex.assert_trees_all_equal(restored.ppo.params, state.ppo.params)


def test_nonfinite_params_are_detected():
    import types

    import jax.numpy as jnp

    from ghost_jax.teacher.train import params_finite

    def state(w):
        return types.SimpleNamespace(ppo=types.SimpleNamespace(params={"w": w}))

    assert not bool(params_finite(state(jnp.array([1.0, jnp.nan]))))
    assert bool(params_finite(state(jnp.ones(2))))
