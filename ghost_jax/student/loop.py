"""The thin Python loop around compiled DAgger: a teacher run and a latent run make a student.

A student run directory holds ``config.json`` (``kind: student``, the ``StudentConfig``, the
teacher and latent run directories as absolute paths, motions, budget), ``checkpoints/``
(orbax: student parameters, optimiser state, proprio running statistics, per-env DDIM seeds,
key and iteration; env states are not kept, a resumed run starts from fresh resets),
``metrics.csv``, TensorBoard event files (``tb/``) and, after evaluation, ``eval.json`` /
``noise_sweep.json``.

The env is the teacher run's (its ``TrackingConfig``, so the teacher's actor observation is the
one it was trained on; its motions unless ``motions`` is given), with a proprio buffer of
``max(teacher history, StudentConfig.history)`` frames (``TrackingConfig.with_buffer``).
Runs from before ``StudentConfig.history`` and proprio normalisation load as they were
trained: their config reads the teacher's history and ``normalize_proprio=False``, and a
checkpoint without statistics gets the identity (mean 0, std 1). Latents are encoded
once per library with the conditioning run's encoder (the motion AE of a latent run, or the FLD
encoder of an FLD run, with the online fallback where ``fld_fallback`` > 0: picked by the run's
kind, ``conditioning.run_latents``), so a student can be trained or evaluated on clips the
encoder never saw, as long as the feature layout (joints, tracked bodies, frame rate) is the
same. Parameters that turn non-finite stop the run without being saved.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import orbax.checkpoint as ocp

from ghost_jax.conditioning.run_latents import (
    ConditioningRunError,
    check_run_fits,
    conditioning_config,
    library_latents,
)
from ghost_jax.envs.tracking import TrackingEnv
from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    DAMAGED,
    Log,
    NonFiniteParams,
    check_out_dir,
    check_positive,
    compile_in_background,
    expect_kind,
    params_finite,
    restore_newest,
    resume_config,
)
from ghost_jax.student.dagger import (
    Dagger,
    NormState,
    StudentConfig,
    StudentState,
    init_proprio_norm,
    make_dagger,
)
from ghost_jax.teacher.loop import RunConfig, build_env, load_run, run_config_from_dict

KIND = "student"


@dataclasses.dataclass(frozen=True)
class StudentRunConfig:
    """What a student run is made of (``config.json``).

    Attributes:
      student: the DAgger settings (network, rollout, β schedule, latent noise).
      teacher_run, latent_run: run directories of the teacher and of the conditioning: a
        motion-AE latent run or an FLD run (``conditioning.run_latents``, by its kind).
      motions: motion files to train on; empty: the teacher run's motions.
      motion_fps: frame rate of ``motions`` files that carry none.
      total_steps: environment steps (rounded up to whole updates).
      checkpoint_every: updates between checkpoints; keep: checkpoints kept.
      max_minutes: wall-clock budget of this call (checkpoint, then stop).
      teacher_iteration: the teacher checkpoint's iteration this run distils from (recorded
        by its first call; a later call or an export says so when the teacher moved on).
      fld_fallback: k of the FLD online fallback in the latents (0: none; FLD runs only).
    """

    student: StudentConfig
    teacher_run: str
    latent_run: str
    motions: tuple[str, ...] = ()
    motion_fps: float | None = None
    seed: int = 0
    total_steps: int = 1_000_000
    checkpoint_every: int = 5
    keep: int = 3
    max_minutes: float | None = None
    teacher_iteration: int | None = None
    fld_fallback: int = 0

    @property
    def steps_per_iteration(self) -> int:
        return self.student.num_envs * self.student.rollout_steps

    def num_updates(self) -> int:
        per_update = self.steps_per_iteration * self.student.iterations_per_update
        return max(1, -(-self.total_steps // per_update))


@dataclasses.dataclass(frozen=True, eq=False)
class StudentRun:
    """A trained student, loaded for acting (``load_student_run``).

    ``dagger.act(params, proprio_norm, ...)`` is usable; ``dagger.update`` is not (no teacher
    is loaded). ``latents`` (N_frames, L) are those of ``env.lib``, in library order.
    """

    cfg: StudentRunConfig
    dagger: Dagger
    params: dict
    proprio_norm: NormState
    iteration: int
    env: TrackingEnv
    latents: jax.Array


def check_config(cfg: StudentRunConfig) -> None:
    """ValueError for settings that cannot compile (minibatch split, sampler steps)."""
    s = cfg.student
    if s.kind not in ("diffusion", "mlp"):
        raise ValueError(f"student kind {s.kind!r}: expected diffusion or mlp")
    check_positive(steps=cfg.total_steps, checkpoint_every=cfg.checkpoint_every, keep=cfg.keep,
                   iterations_per_update=s.iterations_per_update)
    check_positive(allow_zero=True, minutes=cfg.max_minutes, fld_fallback=cfg.fld_fallback)
    samples = s.num_envs * s.rollout_steps
    if min(s.num_envs, s.rollout_steps, s.num_minibatches, s.num_epochs, s.history) < 1:
        raise ValueError("num_envs, rollout_steps, num_epochs, num_minibatches and history "
                         "must be >= 1")
    if samples % s.num_minibatches:
        raise ValueError(f"num_envs x rollout_steps = {samples} samples do not split into "
                         f"{s.num_minibatches} minibatches")
    if s.kind == "diffusion" and not 1 <= s.ddim_steps <= s.diffusion_steps:
        raise ValueError(f"need 1 <= ddim steps ({s.ddim_steps}) <= diffusion steps "
                         f"({s.diffusion_steps})")


def config_to_dict(cfg: StudentRunConfig) -> dict:
    return json.loads(json.dumps({"kind": KIND, **dataclasses.asdict(cfg)}))


def config_from_dict(d: dict) -> StudentRunConfig:
    """The ``config.json`` dict back; a run from before ``history`` / ``normalize_proprio``
    gets what it was trained with: the teacher run's history and no normalisation."""
    s = dict(d["student"], mlp_hidden=tuple(d["student"]["mlp_hidden"]))
    if "history" not in s:
        teacher = run_config_from_dict(expect_kind(Path(d["teacher_run"]), "teacher"))
        s["history"] = teacher.env.history
    s.setdefault("normalize_proprio", False)
    rest = {k: v for k, v in d.items() if k not in ("kind", "student")}
    return StudentRunConfig(student=StudentConfig(**s), **{**rest,
                                                           "motions": tuple(rest["motions"])})


def check_teacher_iteration(cfg: StudentRunConfig, newest: int, log: Log = print) -> int:
    """The teacher iteration to record: ``cfg``'s, or ``newest`` (the teacher run's newest
    checkpoint) for a new run; says so when the teacher trained on after this run began."""
    if cfg.teacher_iteration is None:
        return newest
    if newest != cfg.teacher_iteration:
        log(f"note: the teacher run {cfg.teacher_run} trained on since this student began: "
            f"distilled from its iteration {cfg.teacher_iteration}, its newest checkpoint is "
            f"iteration {newest}")
    return cfg.teacher_iteration


def _teacher_config(cfg: StudentRunConfig) -> RunConfig:
    return run_config_from_dict(expect_kind(Path(cfg.teacher_run), "teacher"))


def student_env(
    cfg: StudentRunConfig, teacher_cfg: RunConfig, motions: tuple[str, ...] = (),
    fps: float | None = None, log: Log = print,
) -> tuple[TrackingEnv, jax.Array]:
    """The env (teacher run's task with a proprio buffer of at least the student's history;
    ``motions`` or the run's or the teacher's clips) and its latents (N_frames, L), after
    checking that the conditioning run fits its feature layout."""
    latent_cfg = conditioning_config(Path(cfg.latent_run))
    if latent_cfg["robot"] != teacher_cfg.robot:
        raise ConditioningRunError(f"{cfg.latent_run}: a run for robot {latent_cfg['robot']!r}, "
                                   f"the teacher run is for {teacher_cfg.robot!r}")
    if not motions:
        motions, fps = cfg.motions, cfg.motion_fps
    elif fps is None:  # other files at the rate this run's (or its teacher's) were read at
        fps = cfg.motion_fps if cfg.motions else teacher_cfg.motion_fps
    teacher_cfg = dataclasses.replace(teacher_cfg,
                                      env=teacher_cfg.env.with_buffer(cfg.student.history))
    batch = cfg.student.num_envs  # the DAgger rollout's batch (MJX-Warp sizes its contacts by it)
    if motions:
        env = build_env(dataclasses.replace(teacher_cfg, motion_fps=fps), motions, batch)
    else:
        env = build_env(teacher_cfg, num_envs=batch)
    check_run_fits(latent_cfg, env.lib, teacher_cfg.robot, cfg.latent_run)
    if tuple(latent_cfg["clips"]) != env.lib.clip_names:
        log("note: the conditioning run was trained on other clips; encoding this env's clips "
            "with it")
    return env, library_latents(Path(cfg.latent_run), env.lib, cfg.fld_fallback)


def _saved(state: StudentState) -> dict:
    """What a checkpoint keeps (env states are re-sampled on resume)."""
    return {"params": state.params, "opt_state": state.opt_state,
            "proprio_norm": state.proprio_norm, "seeds": state.seeds, "key": state.key,
            "iteration": state.iteration}


def _checkpoint_keys(ckpt_dir: Path) -> set[str] | None:
    """Top-level keys of the newest checkpoint in ``ckpt_dir`` whose metadata reads (None if
    there is none)."""
    if not Path(ckpt_dir).is_dir():
        return None
    with ocp.CheckpointManager(Path(ckpt_dir).resolve(),
                               item_handlers=ocp.StandardCheckpointHandler()) as mgr:
        steps = sorted(mgr.all_steps(), reverse=True)
        for step in steps:  # a damaged newest checkpoint: the restore skips it too
            try:
                return set(mgr.item_metadata(step).keys())
            except DAMAGED:
                continue
        return None if not steps else set()


def restore_latest(ckpt_dir: Path, template: StudentState, log: Log = print,
                   set_aside: bool = False) -> dict | None:
    """The newest usable checkpoint's ``_saved`` dict (readable, finite parameters; see
    ``runs.restore_newest``), shaped like ``template`` (None if none).

    ``template`` may be abstract (``jax.eval_shape`` of ``dagger.init``). A checkpoint from
    before proprio normalisation (no ``proprio_norm``) restores with identity statistics: its
    student was trained on raw proprio.
    """
    tree = _saved(template)
    keys = _checkpoint_keys(ckpt_dir)
    if keys is None:
        return None
    def finite(t: dict) -> bool:
        return bool(params_finite(t["params"]))

    if "proprio_norm" in keys:
        return restore_newest(ckpt_dir, tree, finite, log, set_aside)
    size = template.proprio_norm.mean.shape[-1]
    restored = restore_newest(ckpt_dir, {k: v for k, v in tree.items() if k != "proprio_norm"},
                              finite, log, set_aside)
    return {**restored, "proprio_norm": init_proprio_norm(size)}


def _no_teacher(params: object, obs: jax.Array) -> jax.Array:
    raise RuntimeError("a loaded student run has no teacher: train with train_student")


def load_student_run(
    run_dir: Path, motions: tuple[str, ...] = (), fps: float | None = None, log: Log = print
) -> StudentRun:
    """A student run's newest checkpoint, its env (its clips, or ``motions``) and latents."""
    run_dir = Path(run_dir)
    cfg = config_from_dict(expect_kind(run_dir, KIND))
    teacher_cfg = _teacher_config(cfg)
    env, latents = student_env(cfg, teacher_cfg, motions, fps, log)
    dagger = make_dagger(cfg.student, env, _no_teacher, teacher_cfg.hyper.task)
    template = jax.eval_shape(dagger.init, jax.random.PRNGKey(cfg.seed), env, latents)
    saved = restore_latest(run_dir / "checkpoints", template)
    if saved is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint to evaluate")
    return StudentRun(cfg=cfg, dagger=dagger, params=saved["params"],
                      proprio_norm=saved["proprio_norm"], iteration=int(saved["iteration"]),
                      env=env, latents=latents)


def train_student(
    cfg: StudentRunConfig, run_dir: Path, resume: bool = False, log: Log = print
) -> StudentState:
    """Distil the teacher into a student in ``run_dir`` (or continue it); the final state."""
    run_dir = Path(run_dir)
    check_out_dir(run_dir, KIND, resume)
    config_path = run_dir / "config.json"
    cfg = dataclasses.replace(cfg, teacher_run=str(Path(cfg.teacher_run).resolve()),
                              latent_run=str(Path(cfg.latent_run).resolve()))
    if resume and config_path.exists():
        saved = dataclasses.replace(config_from_dict(expect_kind(run_dir, KIND)),
                                    total_steps=cfg.total_steps, max_minutes=cfg.max_minutes)
        cfg = resume_config(saved, cfg, config_to_dict, log)
    check_config(cfg)
    teacher_cfg = _teacher_config(cfg)
    env, latents = student_env(cfg, teacher_cfg, log=log)
    _, teacher, teacher_state, _ = load_run(Path(cfg.teacher_run))
    cfg = dataclasses.replace(cfg, teacher_iteration=check_teacher_iteration(
        cfg, int(teacher_state.iteration), log))

    def teacher_policy(params: tuple, obs: jax.Array) -> jax.Array:
        return teacher.policy(*params, obs)

    teacher_params = (teacher_state.ppo.params, teacher_state.actor_norm)

    dagger = make_dagger(cfg.student, env, teacher_policy, teacher_cfg.hyper.task)
    t0 = time.time()
    key = jax.random.PRNGKey(cfg.seed)
    update = jax.jit(dagger.update, donate_argnums=(0,))
    # The update (the big program) compiles in a worker thread while init compiles here.
    compiling = compile_in_background(update, jax.eval_shape(dagger.init, key, env, latents),
                                      env, latents, teacher_params)
    state = jax.jit(dagger.init)(key, env, latents)
    ckpt_dir = (run_dir / "checkpoints").resolve()
    resumed = None
    if resume:
        restored = restore_latest(ckpt_dir, state, log, set_aside=True)
        if restored is not None:
            state = state.replace(**restored)
            log(f"resumed from iteration {int(state.iteration)}")
        resumed = int(state.iteration)  # 0 without a checkpoint: earlier rows are dropped
    run_dir.mkdir(parents=True, exist_ok=True)  # every check passed: the run exists from here
    config_path.write_text(json.dumps(config_to_dict(cfg), indent=1))
    update = compiling.result()
    per_update = cfg.student.iterations_per_update
    first, total = int(state.iteration) // per_update, cfg.num_updates()
    options = ocp.CheckpointManagerOptions(max_to_keep=cfg.keep)
    with ocp.CheckpointManager(ckpt_dir, options=options) as mgr, RunLog(
            run_dir, "student", total, first, resume, checkpoint_every=cfg.checkpoint_every,
            max_minutes=cfg.max_minutes, t0=t0, log=log, resumed_iteration=resumed) as run_log:
        pending = None  # an update's result before its parameters are checked
        try:
            for u in range(first, total):
                tu = time.time()
                pending, metrics = update(state, env, latents, teacher_params)  # donates state
                if not bool(params_finite(pending.params)):
                    raise NonFiniteParams(f"student parameters became non-finite at update {u}; "
                                          "newest checkpoint kept")
                state, pending = pending, None
                iteration = int(state.iteration)
                run_log.log_update(metrics, iteration=iteration,
                                   steps_per_iteration=cfg.steps_per_iteration,
                                   iterations=per_update, started=tu,
                                   shown=(("action mse", "student/action_mse", ".4f"),
                                          ("fail", "episode/failure_rate", ".2f")))
                if run_log.save_or_stop(mgr, u, iteration, _saved(state)):
                    break
        except KeyboardInterrupt:  # a second Ctrl-C, or one outside the loop's deferral
            run_log.save_last(mgr, (pending, state), lambda t: bool(params_finite(t.params)),
                              _saved)
            raise
        mgr.wait_until_finished()
    if run_log.interrupted:  # Ctrl-C: saved after the update it came in; stop like one
        raise KeyboardInterrupt
    return state
