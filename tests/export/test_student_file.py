"""Student files: round trip, parity of the stored student and encoder with JAX, CPU MuJoCo
playback and evaluation (API and CLI), and clear errors for bad files.

The student (W = 32, depth 1), the MotionAE (L = 8, W = 4, hidden 32), the student's proprio
statistics and the teacher actor are random (shapes from ``jax.eval_shape``: nothing trains),
and the file is written by ``build_student_file`` / ``save_student_file``, the functions
``export_student`` ends with. The teacher's history is 2 frames, the student's 3, so playback
keeps a 3-frame proprio buffer of which the teacher's actor observation stacks 2.
"""

from __future__ import annotations

import dataclasses
import json
import types

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest
from flax import serialization

from ghost_jax.cli.main import main
from ghost_jax.conditioning.latent_run import LatentRunConfig, latent_config_dict
from ghost_jax.conditioning.motion_ae import (
    FeatureStats,
    MotionAE,
    MotionAEParams,
    encode_library,
    num_motion_features,
)
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.eval.mujoco_sim import MujocoRunner, evaluate_mujoco
from ghost_jax.export import (
    PolicyFileError,
    StudentFile,
    build_policy_file,
    build_student_file,
    library_latents,
    load_policy_file,
    load_student_file,
    policy_kind,
    read_policy,
    save_policy_file,
    save_student_file,
)
from ghost_jax.export.numpy_policy import unflatten
from ghost_jax.export.numpy_student import StudentArch
from ghost_jax.export.policy_file import flatten_params
from ghost_jax.motion.formats import save_canonical
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.nets import NetworkConfig, make_actor_critic
from ghost_jax.robots import load_robot
from ghost_jax.student import loop
from ghost_jax.student.dagger import StudentConfig, init_proprio_norm, make_dagger
from ghost_jax.student.denoiser import DiffusionStudent
from ghost_jax.teacher import loop as teacher_loop
from ghost_jax.teacher.train import TeacherConfig

STUDENT = StudentConfig(kind="diffusion", history=3, width=32, depth=1, diffusion_steps=10,
                        ddim_steps=2)
TEACHER_H = 2
SUMMARY_KEYS = {"success", "steps", "e_mpjpe", "e_mpkpe", "e_mpkpe_local", "e_vel"}


def _random(shapes, rng: np.random.Generator, scale: float = 0.1):
    """Random float32 leaves shaped like ``shapes`` (an ``eval_shape`` tree)."""
    return jax.tree.map(lambda x: jnp.asarray(scale * rng.normal(size=x.shape), jnp.float32),
                        shapes)


@pytest.fixture(scope="module")
def parts():
    """(teacher PolicyFile, student variables, ae, ae params, library of a short 'stand',
    the clip, the student's proprio statistics)."""
    spec = load_robot("g1")
    rng = np.random.default_rng(0)
    env_cfg = TrackingConfig(history=TEACHER_H, future_steps=(1,))
    actor_spec = O.actor_spec(env_cfg, spec.num_joints)
    net_cfg = NetworkConfig(kind="mlp", actor_hidden=(16,), critic_hidden=(8,))
    network = make_actor_critic(net_cfg, actor_spec.size, 8, spec.num_joints)
    teacher = build_policy_file(net_cfg, _random(jax.eval_shape(
        network.init, jax.random.PRNGKey(0)), rng), spec, env_cfg, actor_spec,
        source={"motions": ["builtin"]})
    a = spec.num_joints
    p = STUDENT.history * sum(O.proprio_sizes(a).values())
    ae = MotionAE(num_features=num_motion_features(a, len(spec.tracked_bodies)), window=4,
                  latent_dim=8, hidden=(32,))
    ae_net = _random(jax.eval_shape(ae.init, jax.random.PRNGKey(0)).net, rng)
    stats = FeatureStats(mean=jnp.asarray(rng.normal(size=ae.num_features), jnp.float32),
                         std=jnp.asarray(rng.uniform(0.5, 2.0, ae.num_features), jnp.float32))
    variables = _random(jax.eval_shape(
        DiffusionStudent(a, width=STUDENT.width, depth=STUDENT.depth).init,
        jax.random.PRNGKey(0), jnp.zeros((1, a)), jnp.zeros((1,), jnp.int32),
        jnp.zeros((1, ae.latent_dim)), jnp.zeros((1, p))), rng, 0.3)
    clip = load_clips(spec, ("stand",))[0]
    short = dataclasses.replace(clip, root_pos=clip.root_pos[:25],
                                root_quat=clip.root_quat[:25], joint_pos=clip.joint_pos[:25])
    lib = build_library([short], spec)
    norm = init_proprio_norm(p).replace(
        mean=jnp.asarray(0.1 * rng.normal(size=p), jnp.float32),
        std=jnp.asarray(rng.uniform(0.5, 2.0, p), jnp.float32))
    return teacher, variables, ae, MotionAEParams(net=ae_net, stats=stats), lib, short, norm


@pytest.fixture(scope="module")
def student_path(parts, tmp_path_factory):
    teacher, variables, ae, ae_params, lib, _, norm = parts
    sf = build_student_file(teacher, StudentArch.from_config(STUDENT, teacher.action_size),
                            variables, ae, ae_params, lib.fps, {"motions": ["stand"]},
                            history=STUDENT.history, proprio_norm=norm)
    return save_student_file(sf, tmp_path_factory.mktemp("student") / "student.npz"), sf


def test_round_trip(student_path):
    path, sf = student_path
    loaded = load_student_file(path)
    assert isinstance(loaded, StudentFile) and policy_kind(loaded) == "student"
    assert loaded.arch == sf.arch and loaded.encoder == json.loads(json.dumps(sf.encoder))
    assert loaded.proprio == sf.proprio and loaded.proprio_history == STUDENT.history
    assert loaded.proprio_size == STUDENT.history * (6 + 3 * sf.action_size)
    assert {"student/proprio_norm/mean", "student/proprio_norm/std"} <= set(loaded.student_params)
    for mine, theirs in ((loaded.student_params, sf.student_params),
                         (loaded.encoder_params, sf.encoder_params), (loaded.params, sf.params)):
        assert mine.keys() == theirs.keys()
        for k in mine:
            np.testing.assert_array_equal(mine[k], theirs[k], err_msg=k)
    for name in ("default_joint_pos", "kp", "kd", "action_scale"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(sf, name))
    assert loaded.joint_names == sf.joint_names and loaded.model_hash == sf.model_hash
    assert loaded.control_dt == sf.control_dt and loaded.physics_dt == sf.physics_dt
    assert loaded.source["motions"] == ["stand"] and "teacher" in loaded.source
    # The same file is a valid teacher policy file (the teacher's actor and robot facts).
    teacher = load_policy_file(path)
    assert policy_kind(teacher) == "teacher" and teacher.network == sf.network
    # The teacher's env config; the student's keeps a buffer of the student's 3 frames.
    assert teacher.tracking_config() == TrackingConfig(history=TEACHER_H, future_steps=(1,))
    assert loaded.tracking_config() == TrackingConfig(history=TEACHER_H, future_steps=(1,),
                                                      proprio_buffer=STUDENT.history)


def _assert_matches_jax(sf, variables, norm, ae, ae_params, lib) -> None:
    """The NumPy student and encoder of ``sf`` equal DAgger's ``act`` with ``variables`` and
    ``encode_library`` with ``ae_params``."""
    a, b = sf.action_size, 3
    rng = np.random.default_rng(1)
    latent = rng.normal(size=(b, sf.latent_dim)).astype(np.float32)
    proprio = rng.normal(size=(b, sf.proprio_size)).astype(np.float32)
    seeds, step = jax.random.split(jax.random.PRNGKey(2), b), 7
    dagger = make_dagger(STUDENT, types.SimpleNamespace(action_size=a), None)
    want = jax.jit(dagger.act, static_argnums=5)(variables, norm, latent, proprio, seeds, step)
    noise = jax.vmap(lambda s: jax.random.normal(jax.random.fold_in(s, step), (a,)))(seeds)
    got = sf.student().act(latent, proprio, np.asarray(noise))
    # Random weights give actions up to ~100: float32 rounding (~1e-7 relative) summed in a
    # different order is then ~1e-5 absolute, so the tolerance follows the actions' scale.
    scale = max(float(np.abs(np.asarray(want)).max()), 1.0)
    np.testing.assert_allclose(got, np.asarray(want), atol=1e-6 * scale, rtol=1e-5)
    np.testing.assert_allclose(library_latents(sf, lib), np.asarray(
        encode_library(ae, ae_params, lib)), atol=1e-5, rtol=1e-5)


def test_numpy_student_and_encoder_match_jax(parts, student_path):
    _, variables, ae, ae_params, lib, _, norm = parts
    _assert_matches_jax(load_student_file(student_path[0]), variables, norm, ae, ae_params, lib)


def test_half_precision_student_keeps_parity(parts, student_path, tmp_path):
    """A student file with float16 weights: its NumPy student and encoder equal the JAX ones
    on the rounded weights (statistics kept as they were)."""
    from ghost_jax.export.half import half_policy_file

    _, variables, ae, ae_params, lib, _, norm = parts
    sf = half_policy_file(student_path[0], tmp_path / "half.npz")
    assert isinstance(sf, StudentFile)
    assert sf.student_params["student/proprio_norm/std"].dtype == np.float32
    assert {v.dtype for k, v in sf.encoder_params.items() if k.startswith("net/")} == {
        np.dtype("float16")}

    def rounded(tree):
        return jax.tree.map(lambda x: jnp.asarray(x, jnp.float16).astype(jnp.float32), tree)

    _assert_matches_jax(sf, rounded(variables), norm, ae,
                        ae_params.replace(net=rounded(ae_params.net)), lib)


def test_mujoco_playback(student_path, parts):
    path = student_path[0]
    lib = parts[4]
    # The runner keeps the student's 3 frames; the teacher's actor observation stacks 2.
    sf = load_student_file(path)
    runner = MujocoRunner(sf, lib)
    frame = 6 + 3 * sf.action_size
    assert runner.cfg.buffer_frames == STUDENT.history
    assert runner.obs.shape == (O.actor_spec(load_policy_file(path).tracking_config(),
                                             sf.action_size).size,)
    for _ in range(3):
        runner.step()
    history = np.asarray(runner.history)
    assert history.shape == (STUDENT.history, frame)
    np.testing.assert_array_equal(runner.actor_spec.split(runner.obs)["joint_pos"],
                                  history[:TEACHER_H, 6:6 + sf.action_size].reshape(-1))
    result = evaluate_mujoco(path, lib, max_steps=20)
    assert result["kind"] == "student" and result["sim"] == "mujoco"
    assert set(result["overall"]) >= SUMMARY_KEYS - {"steps"}
    assert set(result["clips"]["stand"]) >= SUMMARY_KEYS
    assert all(np.isfinite(v) for v in result["overall"].values())
    assert 1 <= result["clips"]["stand"]["steps"] <= 20
    again = evaluate_mujoco(path, lib, max_steps=20)  # seeded noise: reproducible
    assert again["overall"] == result["overall"]


def test_cli_play_and_eval(student_path, parts, tmp_path, capsys):
    path = str(student_path[0])
    motion = str(save_canonical(parts[5], tmp_path / "stand_short.npz", load_robot("g1")))
    assert main(["play", path, "--motion", motion, "--steps", "5"]) == 0
    assert "5 steps" in capsys.readouterr().out
    assert main(["eval", path, "--sim", "mujoco", "--motions", motion, "--json",
                 "--out", str(tmp_path / "report")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "student" and set(result["overall"]) >= SUMMARY_KEYS - {"steps"}


def test_bad_student_files(student_path, parts, tmp_path):
    path = student_path[0]
    raw = path.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(PolicyFileError, match="truncated or corrupt"):
        load_student_file(tmp_path / "trunc.npz")
    teacher = save_policy_file(parts[0], tmp_path / "teacher.npz")
    with pytest.raises(PolicyFileError, match="not a student file"):
        load_student_file(teacher)
    assert policy_kind(read_policy(teacher)) == "teacher"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")[()]))
    dropped = next(k for k in arrays if k.startswith("student/denoiser/block_0"))
    del arrays[dropped], meta["arrays"][dropped]
    with open(tmp_path / "broken.npz", "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(PolicyFileError, match="student does not form"):
        load_student_file(tmp_path / "broken.npz")
    del meta["student"]["encoder"]
    with open(tmp_path / "nosection.npz", "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(PolicyFileError, match="lacks"):
        load_student_file(tmp_path / "nosection.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")[()]))
    arrays["student/proprio_norm/mean"] = arrays["student/proprio_norm/mean"][:-1]
    arrays["student/proprio_norm/std"] = arrays["student/proprio_norm/std"][:-1]
    for k in ("mean", "std"):
        meta["arrays"][f"student/proprio_norm/{k}"] = [arrays[f"student/proprio_norm/{k}"].size]
    with open(tmp_path / "badnorm.npz", "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(PolicyFileError, match="proprio statistics of shape"):
        load_student_file(tmp_path / "badnorm.npz")


def test_student_file_without_statistics(student_path, parts, tmp_path):
    """A file from before proprio normalisation loads and acts on raw proprio (the identity),
    as its student was trained."""
    path, sf = student_path
    variables = parts[1]
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if not k.startswith("student/proprio_norm/")}
    meta = json.loads(str(arrays.pop("meta")[()]))
    meta["arrays"] = {k: v for k, v in meta["arrays"].items() if k in arrays}
    with open(tmp_path / "old.npz", "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    old = load_student_file(tmp_path / "old.npz").student()
    assert old.proprio_mean is None
    rng = np.random.default_rng(4)
    latent = rng.normal(size=(2, sf.latent_dim)).astype(np.float32)
    proprio = rng.normal(size=(2, sf.proprio_size)).astype(np.float32)
    seeds = jax.random.split(jax.random.PRNGKey(5), 2)
    act = make_dagger(STUDENT, types.SimpleNamespace(action_size=sf.action_size), None).act
    want = jax.jit(act, static_argnums=5)(variables, init_proprio_norm(sf.proprio_size), latent,
                                          proprio, seeds, 3)
    noise = jax.vmap(lambda s: jax.random.normal(jax.random.fold_in(s, 3),
                                                 (sf.action_size,)))(seeds)
    np.testing.assert_allclose(old.act(latent, proprio, np.asarray(noise)), np.asarray(want),
                               atol=1e-5, rtol=1e-5)


def _save_checkpoint(ckpt_dir, step: int, tree) -> None:
    with ocp.CheckpointManager(ckpt_dir.resolve()) as mgr:
        mgr.save(step, args=ocp.args.StandardSave(tree))
        mgr.wait_until_finished()


def _student_run(run_dir, student: StudentConfig, t_cfg, lib, rng, *, legacy: bool) -> dict:
    """A student run directory as ``train_student`` writes it, its checkpoint (iteration 5)
    random; ``legacy``: as written before ``history`` and proprio statistics existed. Returns
    the saved tree."""
    run_dir.mkdir()
    s_cfg = loop.StudentRunConfig(student=student, teacher_run=str(run_dir.parent / "teacher"),
                                  latent_run=str(run_dir.parent / "latent"))
    config = loop.config_to_dict(s_cfg)
    if legacy:
        for k in ("history", "normalize_proprio"):
            del config["student"][k]
    (run_dir / "config.json").write_text(json.dumps(config))
    env = teacher_loop.build_env(dataclasses.replace(t_cfg,
                                                     env=t_cfg.env.with_buffer(student.history)))
    dagger = make_dagger(student, env, None)
    shapes = jax.eval_shape(dagger.init, jax.random.PRNGKey(0), env,
                            jnp.zeros((lib.frames.joint_pos.shape[0], 8)))
    saved = jax.tree.map(lambda x: (rng.normal(size=x.shape) * 0.1).astype(x.dtype)
                         if jnp.issubdtype(x.dtype, jnp.floating) else np.zeros(x.shape, x.dtype),
                         loop._saved(shapes))
    if legacy:
        del saved["proprio_norm"]
    _save_checkpoint(run_dir / "checkpoints", 5, {**saved, "iteration": np.int32(5)})
    return saved


def test_export_student_run(parts, tmp_path, capsys):
    """Teacher, latent and student run directories as their loops write them (checkpoints of
    random values: nothing trains or compiles an env), exported by ``ghost-jax export``; and a
    student run from before proprio statistics, exported as it was trained (the teacher's
    history, identity statistics)."""
    teacher_pf, _, ae, ae_params, lib, short, _ = parts
    spec = load_robot("g1")
    motion = str(save_canonical(short, tmp_path / "stand_short.npz", spec))
    rng = np.random.default_rng(3)
    t_cfg = teacher_loop.RunConfig(
        teacher=TeacherConfig(num_envs=2, network=NetworkConfig(
            kind="mlp", actor_hidden=(16,), critic_hidden=(8,))),
        env=teacher_pf.tracking_config(), motions=(motion,))
    for name in ("teacher", "latent"):
        (tmp_path / name).mkdir()
    (tmp_path / "teacher" / "config.json").write_text(
        json.dumps(teacher_loop.run_config_to_dict(t_cfg)))
    _save_checkpoint(tmp_path / "teacher" / "checkpoints", 3, {
        "ppo": {"params": {"actor": unflatten(teacher_pf.params, "actor")}},
        "actor_norm": {"mean": teacher_pf.obs_mean, "std": teacher_pf.obs_std},
        "iteration": np.int32(3)})
    (tmp_path / "latent" / "config.json").write_text(json.dumps(
        latent_config_dict(LatentRunConfig(latent_dim=8, window=4, hidden=(32,),
                                           motions=(motion,)), ae, lib)))
    (tmp_path / "latent" / "params.msgpack").write_bytes(serialization.to_bytes(ae_params))
    student = dataclasses.replace(STUDENT, num_envs=2)
    saved = _student_run(tmp_path / "student", student, t_cfg, lib, rng, legacy=False)
    assert main(["export", str(tmp_path / "student")]) == 0
    assert "diffusion student" in capsys.readouterr().out
    sf = load_student_file(tmp_path / "student" / "student.npz")
    assert sf.source["iteration"] == 5 and sf.source["teacher"]["iteration"] == 3
    assert sf.proprio_history == STUDENT.history
    want = flatten_params({"student": {**saved["params"]["params"], "proprio_norm": {
        "mean": saved["proprio_norm"].mean, "std": saved["proprio_norm"].std}}})
    assert sf.student_params.keys() == want.keys()
    for k, v in want.items():
        np.testing.assert_array_equal(sf.student_params[k], v, err_msg=k)
    np.testing.assert_array_equal(sf.params["actor/out/kernel"],
                                  teacher_pf.params["actor/out/kernel"])
    # The legacy run: its config reads the teacher's history, its checkpoint has no statistics.
    old = dataclasses.replace(student, history=TEACHER_H)
    saved = _student_run(tmp_path / "old", old, t_cfg, lib, rng, legacy=True)
    run = loop.load_student_run(tmp_path / "old", log=lambda _: None)
    assert run.cfg.student.history == TEACHER_H and not run.cfg.student.normalize_proprio
    assert main(["export", str(tmp_path / "old")]) == 0
    sf = load_student_file(tmp_path / "old" / "student.npz")
    assert sf.proprio_history == TEACHER_H
    np.testing.assert_array_equal(sf.student_params["student/proprio_norm/mean"], 0.0)
    np.testing.assert_array_equal(sf.student_params["student/proprio_norm/std"], 1.0)
    np.testing.assert_array_equal(sf.student_params["student/denoiser/in_proj/kernel"],
                                  saved["params"]["params"]["denoiser"]["in_proj"]["kernel"])
    # A content + style run: its style layers and strength travel; playback feeds the style.
    styled = dataclasses.replace(student, style_source="latent", style_strength=0.6)
    styled_saved = _student_run(tmp_path / "styled", styled, t_cfg, lib, rng, legacy=False)
    assert "style_0" in styled_saved["params"]["params"]["denoiser"]
    assert main(["export", str(tmp_path / "styled")]) == 0
    styled_sf = load_student_file(tmp_path / "styled" / "student.npz")
    assert styled_sf.arch.style_dim == 8 and styled_sf.arch.style_strength == 0.6
    np.testing.assert_array_equal(styled_sf.student_params["student/denoiser/style_0/kernel"],
                                  styled_saved["params"]["params"]["denoiser"]["style_0"]["kernel"])
    runner = MujocoRunner(styled_sf, lib)
    assert runner.styled and runner.style_latents is runner.latents

    def first_action(style, alpha):
        runner.reset(0)
        runner.style_latents, runner.alpha = style, alpha
        return runner.act()

    z = np.zeros_like(runner.latents)
    np.testing.assert_array_equal(first_action(z, 0.0), first_action(runner.latents, 0.0))
    assert not np.allclose(first_action(z, 1.0), first_action(runner.latents, 1.0))
