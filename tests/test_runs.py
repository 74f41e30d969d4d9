"""Run directories: file names (evaluations of other motions, latent noise or perturbations are
written beside the run's own result, never over it), restoring past bad checkpoints, the
checks that keep a run from being overwritten or resumed with other settings unnoticed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from ghost_jax.eval.mujoco_sim import Perturbation
from ghost_jax.eval.report import report_name
from ghost_jax.runs import (
    UnusableCheckpoints,
    check_out_dir,
    check_positive,
    eval_file_name,
    last_alive,
    params_finite,
    restore_newest,
    restore_newest_step,
    resume_differences,
)


def test_eval_file_names():
    assert eval_file_name() == "eval.json"  # the run's clips, no noise: what training writes
    assert eval_file_name(("data/dance/J_Walk.csv.gz",)) == "eval_J_Walk.json"
    assert eval_file_name(("a.npz", "b.npz", "c.npz")) == "eval_a+2.json"
    assert eval_file_name((), 0.2) == "eval_noise0.2.json"
    assert eval_file_name(("my clip.csv",), 0.1) == "eval_my-clip_noise0.1.json"


def test_sim2sim_report_names():
    assert report_name(Perturbation()) == "sim2sim"
    assert report_name(Perturbation(seed=3)) == "sim2sim"  # a seed alone perturbs nothing
    assert (report_name(Perturbation(friction_scale=0.5, action_latency=1, seed=2))
            == "sim2sim_friction_scale0.5_action_latency1_seed2")


def _save(ckpt, steps):
    with ocp.CheckpointManager(ckpt) as mgr:
        for step, w in steps.items():
            mgr.save(step, args=ocp.args.StandardSave({"w": w}))
        mgr.wait_until_finished()


def test_restore_skips_nonfinite_and_unreadable_checkpoints(tmp_path):
    ckpt = (tmp_path / "checkpoints").resolve()
    _save(ckpt, {1: jnp.ones(3), 2: jnp.full(3, 2.0), 3: jnp.array([3.0, jnp.nan, 3.0])})
    for f in (ckpt / "2").rglob("*"):  # step 2's data files overwritten: unreadable
        if f.is_file() and f.stat().st_size > 0 and "metadata" not in f.name:
            f.write_bytes(np.random.default_rng(0).bytes(f.stat().st_size))
    tree = {"w": jnp.zeros(3)}
    notes = []

    def finite(t):
        return bool(params_finite(t))

    assert float(restore_newest(ckpt, tree)["w"][0]) == 3.0  # no check: the newest
    restored = restore_newest(ckpt, tree, finite, notes.append)
    np.testing.assert_array_equal(restored["w"], np.ones(3))  # 3 non-finite, 2 unreadable
    assert "checkpoint 3" in notes[0] and "non-finite parameters" in notes[0]
    assert "checkpoint 2" in notes[1] and "unreadable" in notes[1]
    assert sorted(p.name for p in ckpt.iterdir()) == ["1", "2", "3"]  # a read moves nothing
    restore_newest(ckpt, tree, finite, notes.append, set_aside=True)  # a resume sets them aside
    assert sorted(p.name for p in ckpt.iterdir()) == ["1"]
    assert sorted(p.name for p in (tmp_path / "checkpoints.skipped").iterdir()) == ["2", "3"]
    _save(ckpt, {3: jnp.full(3, jnp.nan)})  # the resumed run saved 3 again, non-finite again
    restore_newest(ckpt, tree, finite, notes.append, set_aside=True)
    assert sorted(p.name for p in (tmp_path / "checkpoints.skipped").iterdir()) == [
        "2", "3", "3.1"]
    assert restore_newest(tmp_path / "none", tree) is None
    bad = (tmp_path / "bad").resolve()
    _save(bad, {5: jnp.full(3, jnp.inf)})
    with pytest.raises(UnusableCheckpoints, match=r"none of the checkpoints \[5\] is usable"):
        restore_newest(bad, tree, finite, notes.append)


def test_partial_restore_reads_a_subtree_as_numpy(tmp_path):
    """What an export does: the actor out of a whole train state, without a device."""
    ckpt = (tmp_path / "checkpoints").resolve()
    with ocp.CheckpointManager(ckpt) as mgr:
        for step, w in ((1, 1.0), (2, np.nan)):
            mgr.save(step, args=ocp.args.StandardSave({"w": jnp.full(3, w), "opt": jnp.ones(4)}))
        mgr.wait_until_finished()
    item = {"w": jax.ShapeDtypeStruct((3,), np.float32)}
    step, tree = restore_newest_step(ckpt, item, lambda t: bool(np.all(np.isfinite(t["w"]))),
                                     log=lambda *_: None, partial=True, numpy=True)
    assert step == 1 and set(tree) == {"w"} and isinstance(tree["w"], np.ndarray)
    # on the device: what a resume of a checkpoint with parts the run no longer keeps does
    tree = restore_newest(ckpt, item, lambda t: bool(np.all(np.isfinite(t["w"]))),
                          log=lambda *_: None, partial=True)
    assert set(tree) == {"w"} and isinstance(tree["w"], jax.Array)
    np.testing.assert_array_equal(tree["w"], np.ones(3))
    with pytest.raises(UnusableCheckpoints):  # without partial, the extra part is a mismatch
        restore_newest(ckpt, item, log=lambda *_: None)


def test_last_alive_skips_donated_and_rejected_states():
    donated, good, older = jnp.ones(2), jnp.full(2, 2.0), jnp.zeros(2)
    donated.delete()  # what a jitted update with donate_argnums leaves of its input
    assert last_alive(({"w": donated}, {"w": good}), lambda t: True)["w"] is good
    assert last_alive((None, {"w": good}), lambda t: False) is None
    assert last_alive((None, {"w": older}), lambda t: True)["w"] is older


def test_run_dir_checks(tmp_path):
    (tmp_path / "config.json").write_text('{"kind": "student"}')
    with pytest.raises(ValueError, match="holds a student run; choose another --out"):
        check_out_dir(tmp_path, "latent", resume=True)
    check_out_dir(tmp_path, "student", resume=False)  # a config but no checkpoints yet
    (tmp_path / "checkpoints" / "4").mkdir(parents=True)
    with pytest.raises(ValueError, match="already holds a student run: pass --resume"):
        check_out_dir(tmp_path, "student", resume=False)
    check_out_dir(tmp_path, "student", resume=True)
    check_out_dir(tmp_path / "new", "teacher", resume=False)
    with pytest.raises(ValueError, match=r"must be > 0: num_envs = 0, steps = -3"):
        check_positive(num_envs=0, rollout_steps=4, steps=-3, minutes=None)
    check_positive(allow_zero=True, minutes=0.0)


def test_resume_differences():
    saved = {"seed": 0, "teacher": {"hidden": [512, 256], "lr": 1e-3}, "motions": []}
    given = {"seed": 0, "teacher": {"hidden": [32], "lr": 1e-3}, "motions": ["a.csv"]}
    assert resume_differences(saved, given) == [
        'motions: run [], given ["a.csv"]', "teacher.hidden: run [512, 256], given [32]"]
    assert resume_differences(saved, saved) == []


def test_resumed_log_drops_rows_after_the_restored_checkpoint(tmp_path):
    import csv

    from ghost_jax.run_log import RunLog

    def write(rows):
        with (tmp_path / "metrics.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, ["iteration", "env_steps", "run_wall_s"])
            w.writeheader()
            w.writerows(rows)

    def rows():
        return [int(r["iteration"]) for r in csv.DictReader((tmp_path / "metrics.csv").open())]

    logged = [{"iteration": i, "env_steps": 16 * i, "run_wall_s": 10.0 * i} for i in (1, 2, 3)]
    write(logged)
    kw = dict(checkpoint_every=1, max_minutes=None, t0=0.0, log=lambda *_: None)
    with RunLog(tmp_path, "t", 5, 2, True, resumed_iteration=2, **kw) as log:
        assert log.wall_before == 20.0  # the kept rows' clock goes on
    assert rows() == [1, 2]
    write(logged)
    with RunLog(tmp_path, "t", 5, 0, True, resumed_iteration=0, **kw) as log:  # no checkpoint
        assert log.wall_before == 0.0
    assert rows() == []
