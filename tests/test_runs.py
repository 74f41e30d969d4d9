"""Run-directory file names: evaluations of other motions, latent noise or perturbations are
written beside the run's own result, never over it."""

from __future__ import annotations

from ghost_jax.eval.mujoco_sim import Perturbation
from ghost_jax.eval.report import report_name
from ghost_jax.runs import eval_file_name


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
