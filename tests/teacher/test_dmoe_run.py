"""ΔMoE, the default teacher network, on the real observation layout and through the CLI.

``dmoe_groups`` against the tracking env's actor terms (each expert sees exactly its nested
slices, and its output moves with those and no other), then ``ghost-jax train teacher`` with
the default network: stopped by its time budget, resumed, exported, the NumPy policy equal to
the JAX one. One tiny run (4 envs x 4 steps, 32-wide experts, ``short_clip_files``), no MJX
evaluation, so the one program compiled here is the ΔMoE update (the resume reuses it:
conftest's ``teacher_builds``).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.nets.actor_critic import NetworkConfig, make_actor
from ghost_jax.nets.moe import DeltaMoE, expert_input_ranges
from ghost_jax.teacher import loop
from ghost_jax.teacher.train import dmoe_groups

PROPRIO = ("gravity", "ang_vel", "joint_pos", "joint_vel", "last_action")
REF_JOINTS = ("ref_joint_pos", "ref_joint_vel")
REF_ANCHOR = ("ref_anchor_pos", "ref_anchor_ori")


def _indices(slices: dict, names: tuple[str, ...]) -> set[int]:
    return {j for n in names for j in range(slices[n].start, slices[n].stop)}


def test_dmoe_groups_nest_the_actor_terms_and_experts_see_only_theirs():
    from ghost_jax.cli.train import TrainTeacher, run_config

    cfg = run_config(TrainTeacher(out=Path("unused")))  # the CLI's default: ΔMoE
    env = loop.build_env(cfg)
    spec = env.actor_spec
    s = spec.slices()
    assert set(s) == {*PROPRIO, *REF_JOINTS, *REF_ANCHOR}  # the layout this test reasons on
    groups = dmoe_groups(env)
    assert cfg.teacher.network.kind == "dmoe" and cfg.teacher.network.condition_groups == groups
    assert [g.name for g in groups] == ["reference_joints", "reference_anchor"]
    ranges = expert_input_ranges(spec.size, [g.slices for g in groups])
    seen = [{j for a, b in r for j in range(a, b)} for r in ranges]
    visible = [PROPRIO, PROPRIO + REF_JOINTS, PROPRIO + REF_JOINTS + REF_ANCHOR]
    assert seen == [_indices(s, names) for names in visible]

    cfg = NetworkConfig(kind="dmoe", actor_hidden=(16,), condition_groups=groups,
                        actor_out_gain=1.0)
    actor = make_actor(cfg, env.action_size)
    obs = jax.random.normal(jax.random.PRNGKey(0), (3, spec.size))
    variables = jax.jit(actor.init)(jax.random.PRNGKey(1), obs)
    experts = jax.jit(lambda v, o: actor.apply(v, o, method=DeltaMoE.expert_actions))
    base = np.asarray(experts(variables, obs))  # (3, n, A)
    for name in s:
        moved = obs.at[:, s[name]].add(1.0)
        out = np.asarray(experts(variables, moved))
        for i, names in enumerate(visible):
            changed = not np.allclose(out[:, i], base[:, i], rtol=0, atol=1e-6)
            assert changed == (name in names), (name, i + 1)


def _train(out, clips, *flags: str) -> int:
    from ghost_jax.cli.main import main

    return main(["train", "teacher", "--out", str(out), "--motions", *clips, "--num-envs", "4",
                 "--rollout-steps", "4", "--iterations-per-update", "1", "--num-epochs", "1",
                 "--num-minibatches", "2", "--num-bins", "4", "--hidden", "32",
                 "--no-evaluate", *flags])


# A whole CLI run (131 s in a suite run on the 2-core dev CPU, mostly the ΔMoE update's
# compile): an integration check, behind `slow` so CI stays inside its limit; resume, export and the
# ΔMoE actor's NumPy parity are each checked in CI elsewhere (tests/teacher/test_loop.py,
# tests/export/test_export.py, tests/teacher/test_dmoe_layouts.py).
@pytest.mark.slow
def test_a_dmoe_teacher_trains_stops_resumes_and_exports(tmp_path, short_clip_files,
                                                         teacher_builds):
    from ghost_jax.cli.main import main
    from ghost_jax.export.policy_file import load_policy_file

    run = tmp_path / "dmoe"
    # The default network; a zero-minute budget stops after the first update, as an
    # interrupted run would.
    assert _train(run, short_clip_files, "--steps", "48", "--minutes", "0") == 0
    saved = json.loads((run / "config.json").read_text())
    net = saved["teacher"]["network"]
    assert net["kind"] == "dmoe"
    _, teacher, first, env = loop.load_run(run)
    assert int(first.iteration) == 1
    groups = dmoe_groups(env)
    assert teacher.cfg.network.condition_groups == groups  # rebuilt from config.json
    actor = first.ppo.params["actor"]
    assert sorted(k for k in actor if k.startswith("experts_")) == [
        "experts_0", "experts_1", "experts_2"]
    widths = [actor[f"experts_{i}"]["hidden_0"]["kernel"].shape[0] for i in range(3)]
    assert widths == [93, 267, env.actor_spec.size]  # proprio, + reference joints, + anchor

    assert _train(run, short_clip_files, "--steps", "32", "--resume") == 0
    _, _, resumed, _ = loop.load_run(run)
    assert int(resumed.iteration) == 2
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["iteration"])) for r in rows] == [1, 2]
    chex.assert_trees_all_equal_shapes(resumed.ppo.params, first.ppo.params)

    assert main(["export", str(run)]) == 0
    pf = load_policy_file(run / "policy.npz")
    assert pf.network["kind"] == "dmoe"
    # observations as the run saw them: its normaliser's mean and std
    norm = resumed.actor_norm
    noise = np.random.default_rng(2).normal(size=(5, env.actor_spec.size))
    obs = np.asarray(norm.mean) + np.asarray(norm.std) * noise
    want = np.asarray(teacher.policy(resumed.ppo.params, resumed.actor_norm, jnp.asarray(obs)))
    np.testing.assert_allclose(pf.policy()(obs.astype(np.float32)), want, rtol=1e-4, atol=1e-5)
    assert float(np.std(want)) > 1e-3  # not the zero output of an untrained net
