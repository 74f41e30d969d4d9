"""Shipped policies: found by name, loadable on a fresh clone, and they track a built-in clip."""

import numpy as np
import pytest

from ghost_jax import pretrained
from ghost_jax.cli.export import resolve_policy
from ghost_jax.eval import mujoco_sim
from ghost_jax.motion.library import load_clips
from ghost_jax.robots import load_robot


def test_every_shipped_policy_has_provenance():
    shipped = pretrained.shipped_policies()
    assert "g1_teacher" in shipped
    for name in shipped:
        prov = pretrained.provenance(name)
        assert prov["name"] == name
        assert {"trained", "data", "figures", "records"} <= set(prov)
        assert prov["trained"]["commit"] and prov["trained"]["command"]
    assert pretrained.resolve("g1_teacher") == shipped["g1_teacher"]
    with pytest.raises(FileNotFoundError, match=r"shipped: .*g1_teacher"):
        pretrained.resolve("no_such_policy")


@pytest.mark.parametrize("name", sorted(pretrained.shipped_policies()))
def test_shipped_policy_plays_a_builtin_clip(name):
    """60 control steps of the squat in CPU MuJoCo: finite actions, no termination, the
    tracked bodies within 0.15 m of the reference on average."""
    pf = resolve_policy(name)
    clips = load_clips(load_robot(pf.robot), ("squat",), None)
    runner = mujoco_sim.MujocoRunner(pf, mujoco_sim.motion_library(clips, pf.robot))
    rec = runner.rollout(0, 60, stop_on_done=False)
    assert len(rec["done"]) == 60
    assert np.all(np.isfinite(rec["error/mpkpe"]))
    assert not np.any(rec["termination"] > 0)
    assert rec["error/mpkpe"].mean() < 0.15
