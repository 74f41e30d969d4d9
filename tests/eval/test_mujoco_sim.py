"""CPU MuJoCo playback: observation parity with the MJX env, terminations, sim-to-sim
evaluation format, reports, video with the reference ghost, and the CLI.

Only ``test_reset_and_observations_match_mjx`` compiles the MJX env (one jitted reset + 4 steps,
about 1-2 minutes on a 2-core CPU); everything else uses small random policies in MuJoCo.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig, default_params, eval_params
from ghost_jax.eval.metrics import STEP_METRICS
from ghost_jax.eval.mujoco_sim import MujocoRunner, Perturbation, evaluate_mujoco
from ghost_jax.export import build_policy_file, save_policy_file
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.nets import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot

SUMMARY_KEYS = {"success", "steps", "e_mpjpe", "e_mpkpe", "e_mpkpe_local", "e_vel", "completion"}


def _policy(env_cfg: TrackingConfig, seed: int = 0, scale: float = 0.05):
    """An untrained MLP PolicyFile for ``env_cfg`` (random small weights, no compile)."""
    spec = load_robot("g1")
    actor_spec = O.actor_spec(env_cfg, spec.num_joints)
    cfg = NetworkConfig(kind="mlp", actor_hidden=(32,), critic_hidden=(8,))
    network = make_actor_critic(cfg, actor_spec.size, 8, spec.num_joints)
    shapes = jax.eval_shape(network.init, jax.random.PRNGKey(0))
    rng = np.random.default_rng(seed)
    params = jax.tree.map(lambda x: scale * rng.normal(size=x.shape).astype(np.float32), shapes)
    return build_policy_file(cfg, params, spec, env_cfg, actor_spec)


@pytest.fixture(scope="module")
def spec():
    return load_robot("g1")


@pytest.fixture(scope="module")
def stand_lib(spec):
    return build_library(load_clips(spec, ("stand",)), spec)


@pytest.fixture(scope="module")
def mjx_trace(spec):
    """An MJX reset at (squat, 1.0 s) and 4 small random-action steps; history 2, no DR."""
    from ghost_jax.envs.tracking import make_tracking_env

    lib = build_library(load_clips(spec, ("wave_right", "squat")), spec)
    cfg = TrackingConfig(history=2, domain_randomization=False)
    env = make_tracking_env(spec, lib, cfg)
    params = eval_params(default_params(lib.num_clips))
    actions = 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (4, env.action_size),
                                       minval=-1.0, maxval=1.0)

    @jax.jit
    def run(env, params, actions):
        state = env.reset_at(jax.random.PRNGKey(0), params, jnp.int32(1), jnp.float32(1.0))

        def body(s, a):
            n = env.step(s, a, params)
            return n, n

        return state, jax.lax.scan(body, state, actions)[1]

    state, traj = jax.device_get(run(env, params, actions))
    return lib, cfg, state, traj, np.asarray(actions)


def test_reset_and_observations_match_mjx(mjx_trace):
    lib, cfg, state, traj, actions = mjx_trace
    assert not np.any(traj.done), "the trace must not auto-reset"
    runner = MujocoRunner(_policy(cfg), lib)
    # Reset: the same reference state and the same first observation.
    obs = runner.reset(1, 1.0)
    np.testing.assert_allclose(runner.data.qpos, state.data.qpos, atol=1e-5)
    np.testing.assert_allclose(runner.data.qvel, state.data.qvel, atol=1e-5)
    np.testing.assert_allclose(obs, state.obs.actor, atol=1e-4)
    np.testing.assert_allclose(runner.history, state.info.history, atol=1e-4)
    # After each step: MJX qpos/qvel copied into MjData give the MJX observation.
    history = state.info.history
    for i in range(len(actions)):
        runner.set_state(traj.data.qpos[i], traj.data.qvel[i], 1, float(traj.info.time[i]),
                         history=history)
        obs = runner.observe(traj.info.last_action[i])
        np.testing.assert_allclose(obs, traj.obs.actor[i], atol=1e-4, err_msg=f"step {i}")
        np.testing.assert_allclose(runner.history, traj.info.history[i], atol=1e-4)
        metrics, causes = runner.errors()
        for k in STEP_METRICS:
            assert metrics[k] == pytest.approx(float(traj.metrics[k][i]), abs=1e-4), k
        assert not any(causes)
        history = traj.info.history[i]
    # MuJoCo physics from the same reset with the same action lands close to MJX's.
    runner.reset(1, 1.0)
    runner.apply(actions[0])
    np.testing.assert_allclose(runner.data.qpos, traj.data.qpos[0], atol=5e-3)


def test_tipped_robot_terminates(stand_lib):
    runner = MujocoRunner(_policy(TrackingConfig()), stand_lib)
    runner.reset(0)
    qpos, qvel = runner.data.qpos.copy(), runner.data.qvel.copy()
    qpos[3:7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]  # on its side
    qpos[2] = 0.3
    runner.set_state(qpos, qvel, 0, 0.0)
    result = runner.step()
    assert result.terminated and not result.truncated
    assert result.cause in ("termination/anchor_height", "termination/anchor_orientation")


def test_evaluate_format_and_perturbations(spec, stand_lib):
    pf = _policy(TrackingConfig())
    result = evaluate_mujoco(pf, stand_lib)
    assert set(result["clips"]) == {"stand"}
    clip = result["clips"]["stand"]
    assert set(clip) == SUMMARY_KEYS
    assert set(result["overall"]) == SUMMARY_KEYS - {"steps"}
    assert result["sim"] == "mujoco" and result["control_dt"] == pytest.approx(0.02)
    series = result["series"]["stand"]
    assert len(series["mpkpe"]) == clip["steps"]
    assert np.mean(series["mpkpe"]) == pytest.approx(clip["e_mpkpe"], abs=1e-4)
    # An untrained policy falls: the failure is the env's termination, before the clip's end.
    if clip["success"] == 0.0:
        assert series["cause"] is not None or max(series["mpkpe"]) > 0.5
    assert clip["steps"] <= 151
    (clip_steps,) = stand_lib.clip_control_steps(0.02)
    assert clip["completion"] == pytest.approx(clip["steps"] / clip_steps)
    perturb = Perturbation(push_interval=0.2, friction_scale=0.5, mass_scale=1.1, obs_noise=1.0,
                           action_latency=1, seed=3)
    pushed = evaluate_mujoco(pf, stand_lib, perturb, max_steps=30)
    assert pushed["perturb"]["action_latency"] == 1 and result["perturbed"] == {}
    assert set(pushed["perturbed"]) == {"push_interval", "friction_scale", "mass_scale",
                                        "obs_noise", "action_latency"}
    assert len(pushed["series"]["stand"]["mpkpe"]) <= 30
    assert pushed["series"]["stand"]["mpkpe"][:30] != series["mpkpe"][:30]
    again = evaluate_mujoco(pf, stand_lib, perturb, max_steps=30)  # seeded: reproducible
    assert again["series"] == pushed["series"]


def test_clip_end_is_at_the_library_control_steps(stand_lib):
    """A clip played to its end truncates at ``clip_control_steps`` (what completion counts)."""
    runner = MujocoRunner(_policy(TrackingConfig()), stand_lib)
    (clip_steps,) = stand_lib.clip_control_steps(0.02)
    for steps_before, truncated in ((clip_steps - 2, False), (clip_steps - 1, True)):
        runner.reset(0, steps_before * 0.02)  # on the reference, one step before that one
        result = runner.apply(np.zeros(29))
        assert not result.terminated and result.truncated == truncated


def test_action_latency_delays_the_action(stand_lib):
    runner = MujocoRunner(_policy(TrackingConfig()), stand_lib, Perturbation(action_latency=1))
    runner.reset(0)
    a = np.full(29, 0.2)
    runner.apply(a)
    np.testing.assert_allclose(runner.data.ctrl, runner.q0)  # the zero action went first
    runner.apply(np.zeros(29))
    np.testing.assert_allclose(runner.data.ctrl, runner.q0 + runner.scale * a)


def test_report_files(tmp_path, stand_lib):
    from ghost_jax.eval.report import write_report

    result = evaluate_mujoco(_policy(TrackingConfig()), stand_lib, max_steps=40)
    files = write_report(result, tmp_path / "report")
    assert json.loads(files["json"].read_text())["clips"]["stand"]["steps"] <= 40
    assert files["png"].stat().st_size > 10_000
    with open(files["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_video_writer_mp4_and_gif_fallback(tmp_path, monkeypatch):
    import sys

    from PIL import Image

    from ghost_jax.eval.video import write_video

    frames = [np.full((48, 64, 3), 20 * i, np.uint8) for i in range(12)]
    try:
        import imageio.v2 as imageio
    except ImportError:
        imageio = None
    if imageio is not None:
        path = write_video(frames, tmp_path / "a.mp4", fps=25)
        assert path.suffix == ".mp4"
        with imageio.get_reader(path) as reader:
            assert reader.count_frames() == 12
    monkeypatch.setitem(sys.modules, "imageio", None)  # as if the "video" extra were absent
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.warns(UserWarning, match="imageio"):
        path = write_video(frames, tmp_path / "b.mp4", fps=25)
    assert path == tmp_path / "b.gif"
    with Image.open(path) as gif:
        assert gif.n_frames == 12


def _gl_or_skip():
    from ghost_jax.eval.video import NoGLBackend, gl_context

    try:
        ctx, backend = gl_context(64, 64)
        ctx.free()
    except NoGLBackend as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")
    return backend


def _count_frames(path) -> int:
    if path.suffix == ".gif":
        from PIL import Image

        with Image.open(path) as gif:
            return gif.n_frames
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        return reader.count_frames()


def test_play_writes_video_with_ghost(tmp_path, stand_lib):
    _gl_or_skip()
    import importlib.util

    from ghost_jax.eval.video import OffscreenRenderer, frame_steps, record

    assert frame_steps(50, 0.02, 50) == list(range(1, 51))
    assert len(frame_steps(50, 0.02, 25)) == 25 and len(frame_steps(50, 0.02, 10)) == 10
    runner = MujocoRunner(_policy(TrackingConfig()), stand_lib)
    suffix = ".mp4" if importlib.util.find_spec("imageio_ffmpeg") else ".gif"
    path, frames, rec = record(runner, 0, tmp_path / f"play{suffix}", steps=50, width=160,
                               height=120, fast=True)
    assert frames == 50 and len(rec["done"]) == 50  # playback does not stop at a fall
    assert path.suffix == suffix and _count_frames(path) == 50
    path, frames, _ = record(runner, 0, tmp_path / "half.gif", steps=50, fps=25, width=160,
                             height=120, fast=True)
    assert frames == 25
    # The ghost is drawn: a frame with it differs from one without it.
    renderer = OffscreenRenderer(runner.model, 160, 120, fast=True)
    runner.reset(0)
    with_ghost = renderer.render(runner.data, runner.reference_qpos()).astype(int)
    without = renderer.render(runner.data).astype(int)
    renderer.close()
    assert np.abs(with_ghost - without).sum() > 1000


def test_cli_play_and_sim_eval(tmp_path, capsys):
    from ghost_jax.cli.main import main

    path = save_policy_file(_policy(TrackingConfig()), tmp_path / "policy.npz")
    assert main(["play", str(path), "--motion", "stand", "--steps", "10"]) == 0
    assert "stand: 10 steps" in capsys.readouterr().out
    out = tmp_path / "report"
    code = main(["eval", str(path), "--sim", "mujoco", "--motions", "stand", "--json",
                 "--out", str(out), "--push-interval", "0.5"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["sim"] == "mujoco" and set(printed["clips"]["stand"]) == SUMMARY_KEYS
    assert printed["perturbed"] == {"push_interval": 0.5} and "series" not in printed
    # named after the perturbation, so it sits beside the unperturbed report
    name = "sim2sim_push_interval0.5_seed0"
    assert (out / f"{name}.json").is_file() and (out / f"{name}.png").is_file()
    # Unperturbed, the report carries the MJX eval.json found beside the policy (same clips).
    mjx = {"success": 1.0, "e_mpjpe": 0.1, "e_mpkpe": 0.2}
    (tmp_path / "eval.json").write_text(json.dumps({"clips": {"stand": {}}, "overall": mjx}))
    assert main(["eval", str(path), "--sim", "mujoco", "--motions", "stand", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mjx_overall"] == mjx
    assert (tmp_path / "sim2sim.json").is_file()
    assert main(["play", str(tmp_path / "missing.npz")]) == 2
    assert "no such policy file" in capsys.readouterr().err


def test_perturbed_clip_does_not_depend_on_the_clips_before_it():
    """Pushes and observation noise are seeded per clip: squat's perturbed result is the same
    whether or not stand was played first."""
    spec = load_robot("g1")
    pf = _policy(TrackingConfig())
    perturb = Perturbation(push_interval=0.1, obs_noise=1.0)
    both = evaluate_mujoco(pf, load_clips(spec, ("stand", "squat")), perturb, max_steps=15)
    alone = evaluate_mujoco(pf, load_clips(spec, ("squat",)), perturb, max_steps=15)
    assert both["series"]["squat"] == alone["series"]["squat"]


def test_clips_played_in_worker_processes_give_the_same_result():
    """``workers=2`` plays each clip in its own spawned process: the same metrics and per-step
    curves as one process (each clip's noise is seeded by its name)."""
    spec = load_robot("g1")
    pf = _policy(TrackingConfig())
    perturb = Perturbation(push_interval=0.1, obs_noise=1.0)
    lib = load_clips(spec, ("stand", "squat"))
    one = evaluate_mujoco(pf, lib, perturb, max_steps=10)
    two = evaluate_mujoco(pf, lib, perturb, max_steps=10, workers=2)
    assert two["series"] == one["series"]
    assert two["overall"] == one["overall"] and two["clips"] == one["clips"]
