"""``skills export|play|eval`` on skill and hlc run directories with stand-in checkpoints (random
parameters written in the runs' checkpoint layout: nothing is trained or compiled; the export
builds the G1 skill env and restores, about 20 s on a 2-core CPU)."""

from __future__ import annotations

import json

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest
import tyro

from ghost_jax.cli.export import Play, run_play
from ghost_jax.cli.skills import TrainHlc, TrainSkills, hlc_run_config, skill_run_config
from ghost_jax.cli.skills_play import (
    SkillsEval,
    SkillsExport,
    SkillsPlay,
    is_skill_policy,
    run_skills_eval,
    run_skills_export,
    run_skills_play,
)
from ghost_jax.export.skill_file import load_skill_file, save_skill_file
from ghost_jax.nets.actor_critic import make_actor_critic
from ghost_jax.skills import hlc_run, run
from ghost_jax.skills.train import checkpoint_tree, make_train
from tests.export.test_skill_file import tiny_skill_file

D = 3


def _save(run_dir, kind, config, step, tree):
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps({"kind": kind, **config}))
    with ocp.CheckpointManager((run_dir / "checkpoints").resolve()) as mgr:
        mgr.save(step, args=ocp.args.StandardSave(tree))
        mgr.wait_until_finished()


def _random_like(tree, rng, scale):
    return jax.tree.map(lambda s: (scale * rng.normal(size=s.shape)).astype(s.dtype)
                        if np.issubdtype(s.dtype, np.floating) else np.zeros(s.shape, s.dtype),
                        tree)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("lacoloco")
    rng = np.random.default_rng(0)
    cfg = skill_run_config(TrainSkills(
        out=root / "skills", num_envs=4, rollout_steps=4, num_epochs=1, num_minibatches=1,
        iterations_per_update=1, disc_batch=16, hidden=(16,), disc_hidden=(16,),
        encoder_hidden=(16,), replay=64, latent_size=D, episode_seconds=1.0))
    env = run.build_env(cfg)
    template = jax.eval_shape(make_train(cfg.train, env).init, jax.random.PRNGKey(0),
                              cfg.hyper, env)
    tree = _random_like(checkpoint_tree(template), rng, 0.01)
    size = env.actor_spec.size
    tree["actor_norm"] = tree["actor_norm"].replace(mean=np.zeros(size, np.float32),
                                                    std=np.ones(size, np.float32))
    _save(root / "skills", "skills", run.run_config_to_dict(cfg), 2, tree)
    hcfg = hlc_run_config(TrainHlc(out=root / "hlc", skills=root / "skills", hidden=(16,)))
    net = make_actor_critic(hcfg.teacher.network, size + 3, 8, D)
    actor = jax.eval_shape(net.init, jax.random.PRNGKey(0))["actor"]
    htree = {"ppo": {"params": {"actor": _random_like(actor, rng, 0.1)}},
             "actor_norm": {"mean": np.zeros(size + 3, np.float32),
                            "std": np.ones(size + 3, np.float32)},
             "iteration": np.int32(7)}
    _save(root / "hlc", "hlc", hlc_run.run_config_to_dict(hcfg), 7, htree)
    return root, tree, htree, env


def test_export_play_and_eval_an_hlc_run(runs, capsys):
    root, tree, htree, env = runs
    assert run_skills_export(tyro.cli(SkillsExport, args=[str(root / "hlc")])) == 0
    sf = load_skill_file(root / "hlc" / "hlc.npz")
    # the file describes the MJX skill env it came from: layout, q0, hand site, timing
    assert sf.obs_spec() == env.actor_spec and sf.hand_site[0] == env.hand_site
    np.testing.assert_allclose(sf.default_joint_pos, env.tracking.default_joint_pos, atol=1e-6)
    assert sf.control_dt == env.control_dt and sf.skill_env_config() == env.cfg
    assert sf.kind == "hlc" and sf.latent_size == D and sf.source["iteration"] == 7
    assert sf.source["skills"]["iteration"] == 0  # the stand-in skill checkpoint's
    np.testing.assert_array_equal(sf.params["actor/trunk/out/kernel"],
                                  np.asarray(tree["ppo"].params["actor"]["trunk"]["out"]
                                             ["kernel"]))
    np.testing.assert_array_equal(sf.hlc_params["actor/out/kernel"],
                                  htree["ppo"]["params"]["actor"]["out"]["kernel"])
    capsys.readouterr()
    path = str(root / "hlc" / "hlc.npz")
    assert run_skills_play(tyro.cli(SkillsPlay, args=[
        path, "--targets", "2", "--seconds", "0.1", "--json"])) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "reach" and len(out["episodes"]) == 2
    assert run_skills_play(tyro.cli(SkillsPlay, args=[
        path, "--mode", "sweep", "--latents", "2", "--seconds", "0.1", "--json"])) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "sweep" and [r["steps"] for r in out["latents"]] == [5, 5]
    report = root / "eval.json"
    assert run_skills_eval(tyro.cli(SkillsEval, args=[
        path, "--episodes", "2", "--seconds", "0.1", "--out", str(report)])) == 0
    assert "foot-force violations/min" in capsys.readouterr().out
    assert json.loads(report.read_text())["episodes"] == 2


def test_a_skill_file_has_no_reach(tmp_path, capsys):
    path = save_skill_file(tiny_skill_file()[0], tmp_path / "s.npz")
    assert is_skill_policy(path) and not is_skill_policy(tmp_path)
    # ghost-jax play hands a skill file to the sweep
    assert run_play(tyro.cli(Play, args=[str(path)])) == 0
    assert "latent  dist m" in capsys.readouterr().out
    with pytest.raises(ValueError, match="has no HLC"):
        run_skills_play(tyro.cli(SkillsPlay, args=[str(path), "--mode", "reach"]))
    with pytest.raises(ValueError, match="--latents must be > 0"):
        run_skills_play(tyro.cli(SkillsPlay, args=[str(path), "--latents", "0"]))
