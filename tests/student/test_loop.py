"""Student loop end to end on the CPU: teacher run + latent run -> student, resume, evaluation.

Two short clips (conftest's ``short_clip_files``, so ``--motions`` is exercised) keep the
evaluation rollouts short; the teacher is conftest's ``tiny_teacher_run`` (the teacher loop
test's), every network is 32 wide, the student reads 3 proprio frames (the teacher 1).
The runs are shared by the module.

The interrupted and the resumed student run are ``ghost-jax train student`` processes, as a
user would start them. Besides testing the CLI, this lets the resumed run load the compiled
update from the persistent compilation cache: a second lowering of the same DAgger update in
one process comes out with other private function names (so another cache key), while a
fresh process lowers it exactly as the first did.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import sys

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest

from ghost_jax.cli.main import main
from ghost_jax.conditioning import MotionAETrainConfig
from ghost_jax.conditioning.latent_run import LatentRunConfig, train_latent
from ghost_jax.student import loop
from ghost_jax.student.dagger import StudentConfig
from ghost_jax.teacher import loop as teacher_loop
from ghost_jax.teacher.train import TeacherHyper, make_train

pytestmark = pytest.mark.heavy(seconds=100)  # a guess (not timed): after the ΔMoE module

SHARED_KEYS = {"success", "e_mpjpe", "e_mpkpe"}


def _quiet(*_):
    pass


def _untrained_teacher_run(cfg: teacher_loop.RunConfig, run_dir) -> None:
    """A teacher run directory as ``teacher.loop.train`` writes it, holding the initial state.

    ``train`` runs at least one PPO update, whose compile alone takes a minute on a 2-core CPU;
    the student only needs a teacher that ``load_run`` can restore.
    """
    env = teacher_loop.build_env(cfg)
    trainer = make_train(cfg.teacher, env)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), TeacherHyper(), env)
    run_dir.mkdir()
    cfg = dataclasses.replace(cfg, teacher=trainer.cfg)
    (run_dir / "config.json").write_text(json.dumps(teacher_loop.run_config_to_dict(cfg)))
    with ocp.CheckpointManager((run_dir / "checkpoints").resolve()) as mgr:
        mgr.save(0, args=ocp.args.StandardSave(teacher_loop.checkpoint_tree(state)))
        mgr.wait_until_finished()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_teacher_run):
    """(root, motion files): a teacher run and a latent run on conftest's two short clips."""
    root = tmp_path_factory.mktemp("student_loop")
    _untrained_teacher_run(tiny_teacher_run, root / "teacher")
    train_latent(LatentRunConfig(latent_dim=8, window=4, hidden=(32,),
                                 motions=tiny_teacher_run.motions,
                                 train=MotionAETrainConfig(steps=5, batch_size=16)),
                 root / "latent", log=_quiet)
    return root, tiny_teacher_run.motions


def _cfg(root) -> loop.StudentRunConfig:
    """The student the CLI calls below train (for the API's error checks)."""
    student = StudentConfig(kind="diffusion", history=3, num_envs=4, rollout_steps=2,
                            num_epochs=1, num_minibatches=2, iterations_per_update=1, width=32,
                            depth=1, diffusion_steps=10, ddim_steps=2)
    return loop.StudentRunConfig(student=student, teacher_run=str(root / "teacher"),
                                 latent_run=str(root / "latent"), total_steps=16)


def _train_cli(root, *extra: str) -> str:
    """``ghost-jax train student`` in a fresh process (same compilation cache); its stdout."""
    args = ["train", "student", "--teacher", str(root / "teacher"), "--latent",
            str(root / "latent"), "--out", str(root / "student"), "--num-envs", "4",
            "--rollout-steps", "2", "--num-epochs", "1", "--num-minibatches", "2",
            "--iterations-per-update", "1", "--width", "32", "--depth", "1",
            "--diffusion-steps", "10", "--history", "3", "--steps", "16",
            "--checkpoint-every", "1",
            "--beta-start", "0.5", "--beta-iterations", "2", "--no-evaluate", *extra]
    cache = jax.config.jax_compilation_cache_dir
    env = dict(os.environ, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1",
               **({"JAX_COMPILATION_CACHE_DIR": cache} if cache else {}))
    done = subprocess.run([sys.executable, "-m", "ghost_jax.cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.fixture(scope="module")
def student_run(runs):
    """A student run interrupted after one iteration (zero-minute budget), then resumed."""
    root = runs[0]
    first = _train_cli(root, "--minutes", "0")
    resumed = _train_cli(root, "--resume")
    return root / "student", first, resumed


def test_train_interrupt_resume(student_run):
    run, first, resumed = student_run
    assert "stopping at the 0.0 min budget (iteration 1)" in first
    assert "resumed from iteration 1" in resumed  # 16 steps / 8 per iteration: 2 in all
    config = json.loads((run / "config.json").read_text())
    assert config["kind"] == "student" and config["student"]["num_envs"] == 4
    assert config["student"]["history"] == 3 and config["student"]["normalize_proprio"]
    assert config["teacher_iteration"] == 0  # the teacher checkpoint it distils from
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["iteration"])) for r in rows] == [1, 2]
    assert [float(r["student/beta"]) for r in rows] == [0.5, 0.25]  # the schedule continued
    assert all(np.isfinite(float(r["student/loss"])) for r in rows)
    assert {p.name for p in (run / "checkpoints").iterdir()} >= {"1", "2"}
    assert any((run / "tb").iterdir())
    # The proprio statistics are checkpointed and continue on resume: 8 samples (4 envs x 2
    # steps) per iteration, 16 after the resumed second one (not 8 from fresh statistics).
    with ocp.CheckpointManager((run / "checkpoints").resolve(),
                               item_handlers=ocp.StandardCheckpointHandler()) as mgr:
        norms = [mgr.restore(step)["proprio_norm"] for step in (1, 2)]
    frame = 6 + 3 * 29
    assert [int(n["count"]["lo"]) for n in norms] == [8, 16]
    assert norms[0]["mean"].shape == (3 * frame,)
    assert not np.allclose(norms[0]["mean"], norms[1]["mean"])
    loaded = loop.load_student_run(run, log=_quiet)
    np.testing.assert_array_equal(np.asarray(loaded.proprio_norm.mean), norms[1]["mean"])
    np.testing.assert_array_equal(np.asarray(loaded.proprio_norm.std), norms[1]["std"])


def test_eval_and_noise_sweep(student_run, capsys):
    run = student_run[0]
    assert main(["student", "eval", str(run), "--noise-sweep", "--sigmas", "0", "0.3"]) == 0
    assert "overall: success" in capsys.readouterr().out
    result = json.loads((run / "eval.json").read_text())
    assert result["iteration"] == 2 and set(result["clips"]) == {"stand", "raise_arms"}
    assert set(result["overall"]) >= SHARED_KEYS
    assert all(np.isfinite(v) for v in result["overall"].values())
    sweep = json.loads((run / "noise_sweep.json").read_text())
    assert sweep["sigmas"] == [0.0, 0.3] and len(sweep["results"]) == 2
    for r in sweep["results"]:
        assert set(r["overall"]) >= SHARED_KEYS
        assert all(np.isfinite(v) for v in r["overall"].values())
    # sigma 0 with the same key is the plain evaluation, step for step.
    assert sweep["results"][0]["overall"] == result["overall"]


def test_bad_inputs(runs, student_run, tmp_path, capsys):
    root = runs[0]
    cfg = _cfg(root)
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        loop.train_student(dataclasses.replace(cfg, teacher_run=str(tmp_path / "no")),
                           tmp_path / "s")
    with pytest.raises(ValueError, match="a latent run, expected a teacher run"):
        loop.train_student(dataclasses.replace(cfg, teacher_run=cfg.latent_run), tmp_path / "s")
    with pytest.raises(ValueError, match="a teacher run, expected a latent run"):
        loop.train_student(dataclasses.replace(cfg, latent_run=cfg.teacher_run), tmp_path / "s")
    with pytest.raises(ValueError, match="holds a teacher run"):
        loop.train_student(cfg, root / "teacher")
    with pytest.raises(ValueError, match="pass --resume"):
        loop.train_student(cfg, student_run[0])
    # A latent run made for another robot layout (here: a 23-joint config).
    other = tmp_path / "latent23"
    other.mkdir()
    latent_cfg = json.loads((root / "latent" / "config.json").read_text())
    (other / "config.json").write_text(json.dumps({**latent_cfg, "num_joints": 23}))
    with pytest.raises(ValueError, match="23 joints"):
        loop.train_student(dataclasses.replace(cfg, latent_run=str(other)), tmp_path / "s")
    with pytest.raises(ValueError, match="minibatches"):
        loop.check_config(dataclasses.replace(
            cfg, student=dataclasses.replace(cfg.student, num_minibatches=3)))
    with pytest.raises(ValueError, match="history"):
        loop.check_config(dataclasses.replace(
            cfg, student=dataclasses.replace(cfg.student, history=0)))
    assert not (tmp_path / "s").exists()  # nothing written on bad input
    # The CLI turns each into one line on stderr and exit code 2.
    assert main(["train", "student", "--teacher", str(tmp_path / "no"), "--latent",
                 cfg.latent_run, "--out", str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.strip().endswith("no such run directory")
    assert main(["student", "eval", str(root / "teacher")]) == 2
    assert "evaluate it with ghost-jax eval" in capsys.readouterr().err


def test_a_teacher_that_trained_on_is_reported():
    cfg = loop.StudentRunConfig(student=StudentConfig(), teacher_run="t", latent_run="l")
    notes = []
    assert loop.check_teacher_iteration(cfg, 40, notes.append) == 40  # a new run records it
    recorded = dataclasses.replace(cfg, teacher_iteration=40)
    assert loop.check_teacher_iteration(recorded, 40, notes.append) == 40 and not notes
    assert loop.check_teacher_iteration(recorded, 70, notes.append) == 40
    assert notes == ["note: the teacher run t trained on since this student began: distilled "
                     "from its iteration 40, its newest checkpoint is iteration 70"]


def test_checkpoint_keys_read_past_a_damaged_newest_checkpoint(tmp_path):
    import jax.numpy as jnp
    import orbax.checkpoint as ocp

    ckpt = (tmp_path / "checkpoints").resolve()
    with ocp.CheckpointManager(ckpt) as mgr:
        for step in (1, 2):
            mgr.save(step, args=ocp.args.StandardSave({"params": jnp.ones(2), "key": step}))
        mgr.wait_until_finished()
    for f in (ckpt / "2").rglob("*"):  # step 2 overwritten, its metadata too
        if f.is_file() and f.stat().st_size > 0:
            f.write_bytes(b"\xff" * f.stat().st_size)
    assert loop._checkpoint_keys(ckpt) == {"params", "key"}
