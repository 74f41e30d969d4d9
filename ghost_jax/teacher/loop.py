"""The thin Python loop around the compiled teacher: logging, checkpoints, resume, NaN guard.

A run directory holds ``config.json`` (everything needed to rebuild env and network),
``checkpoints/`` (orbax, the last ``keep`` saves), ``metrics.csv``, TensorBoard event files and,
after evaluation, ``eval.json``. With ``eval_every`` set, the loop evaluates every clip in MJX
every ``eval_every`` updates and after the last update of the call (``mjx_eval.Evaluator``,
compiled in a worker thread after the first update, while training runs), logs
``eval/success`` etc. in the same rows as the training metrics (NaN in the other rows: success
vs wall-clock) and writes the final result to ``eval.json``. The update itself compiles in a
worker thread while ``init`` compiles. ``--resume`` restores the newest checkpoint (network,
optimiser, normalisers, sampler, iteration, key) and continues; environments restart from
fresh resets. Parameters that turn non-finite stop the run without saving them, so the newest
checkpoint stays the last good one; a restore skips checkpoints that are unreadable or hold
non-finite parameters (a resume moves them to ``checkpoints.skipped/``). Training into a
directory that holds a run needs ``--resume``; a resume uses the run's ``config.json`` (the
command's budget, ``eval_every`` and ``devices`` apply) and says which of the command's other
settings it does not use. Ctrl-C saves the last finished update before stopping. Under
``jax.distributed`` (``ghost_jax.distributed``) every process runs this loop over one global
mesh (``devices`` local devices each); only process 0 writes config, logs and ``eval.json``,
and every process takes part in each orbax save, so a run saved by N processes resumes with N
or with 1.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import orbax.checkpoint as ocp

from ghost_jax import distributed, settings
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.envs.tracking import TrackingEnv, make_tracking_env
from ghost_jax.eval.mjx_eval import Evaluator, eval_row
from ghost_jax.motion.library import DEFAULT_FPS, build_library, load_clips
from ghost_jax.nets.actor_critic import config_from_dict, config_to_dict
from ghost_jax.robots import load_robot
from ghost_jax.run_log import RunLog
from ghost_jax.runs import (
    Log,
    NonFiniteParams,
    check_out_dir,
    check_positive,
    compile_in_background,
    restore_newest,
    resume_config,
    write_eval,
)
from ghost_jax.teacher.train import (
    Teacher,
    TeacherConfig,
    TeacherHyper,
    TrainState,
    make_train,
    params_finite,
)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """What a run was made of (``config.json``)."""

    teacher: TeacherConfig
    env: TrackingConfig = TrackingConfig()
    # traced: PPO, sampler, CaT and task parameters
    hyper: TeacherHyper = dataclasses.field(default_factory=TeacherHyper)
    motions: tuple[str, ...] = ()  # empty: the built-in set
    motion_fps: float | None = None  # frame rate of inputs that carry none
    robot: str = "g1"
    seed: int = 0
    total_steps: int = 1_000_000
    checkpoint_every: int = 5  # updates
    keep: int = 3
    max_minutes: float | None = None  # wall-clock budget of this call (checkpoint, then stop)
    # MJX evaluation of every clip every this many updates and after the call's last update
    # (0: after the last only; None: none, e.g. for throughput runs).
    eval_every: int | None = None
    devices: int = 1  # data-parallel over this many local devices (teacher/parallel.py)

    def num_updates(self) -> int:
        per_update = self.teacher.steps_per_iteration * self.teacher.iterations_per_update
        return max(1, -(-self.total_steps // per_update))


def run_config_to_dict(cfg: RunConfig) -> dict:
    d = dataclasses.asdict(cfg)
    d["teacher"]["network"] = config_to_dict(cfg.teacher.network)
    return json.loads(json.dumps(d))


def run_config_from_dict(d: dict) -> RunConfig:
    t = dict(d["teacher"])
    t["network"] = config_from_dict(t["network"])
    from ghost_jax.rl.ppo_loss import PPOLossConfig

    t["loss"] = PPOLossConfig(**t["loss"])
    env = dict(d["env"])
    env["future_steps"] = tuple(env["future_steps"])
    # runs written before ``hyper`` was saved trained with the defaults
    hyper = settings.from_dict(TeacherHyper(), d.get("hyper", {}), "hyper")
    return RunConfig(teacher=TeacherConfig(**t), env=TrackingConfig(**env), hyper=hyper,
                     **{k: (tuple(v) if k == "motions" else v) for k, v in d.items()
                        if k not in ("teacher", "env", "hyper")})


def build_env(cfg: RunConfig, motions: tuple[str, ...] | None = None,
              num_envs: int | None = None) -> TrackingEnv:
    """The run's env on its clips (or ``motions``).

    ``num_envs``: the largest batch it will be vmapped over (default: the teacher's envs, or
    the clip count where evaluation plays more clips at once). Only MJX-Warp uses it, to size
    its batch-wide contact pool; a smaller batch always fits.
    """
    if cfg.env.physics_impl == "warp" and cfg.devices > 1:
        raise ValueError("physics_impl='warp' runs on one device: its contact pool is one "
                         "array for the whole batch, which data-parallel runs would split")
    spec = load_robot(cfg.robot)
    clips = load_clips(spec, cfg.motions if motions is None else motions, cfg.motion_fps)
    batch = max(num_envs or cfg.teacher.num_envs, len(clips))
    return make_tracking_env(spec, build_library(clips, spec, DEFAULT_FPS), cfg.env,
                             num_envs=batch)


def checkpoint_tree(state: TrainState) -> dict:
    """The parts of the train state a checkpoint keeps (env states are re-sampled; the env's
    parameters follow from the sampler and the run's hyperparameters)."""
    return {"ppo": state.ppo, "actor_norm": state.actor_norm, "critic_norm": state.critic_norm,
            "sampler": state.sampler, "cat": state.cat, "key": state.key,
            "iteration": state.iteration}


def restore_latest(ckpt_dir: Path, template: TrainState, log: Log = print,
                   set_aside: bool = False) -> TrainState | None:
    """The newest usable checkpoint in ``ckpt_dir`` (readable, finite parameters) merged into
    ``template`` (None if there is none; ``runs.restore_newest``)."""
    # partial: checkpoints written before 2026-12-20 also hold the env's parameters
    restored = restore_newest(ckpt_dir, checkpoint_tree(template),
                              valid=lambda t: bool(params_finite(template.replace(**t))),
                              log=log, set_aside=set_aside, partial=True)
    return None if restored is None else template.replace(**restored)


def check_run_config(cfg: RunConfig) -> None:
    """ValueError for settings no run can have (sizes, schedules, devices), before anything is
    built or written."""
    t = cfg.teacher
    check_positive(num_envs=t.num_envs, rollout_steps=t.rollout_steps,
                   iterations_per_update=t.iterations_per_update, num_epochs=t.num_epochs,
                   num_minibatches=t.num_minibatches, num_bins=t.num_bins, steps=cfg.total_steps,
                   checkpoint_every=cfg.checkpoint_every, keep=cfg.keep, devices=cfg.devices)
    check_positive(allow_zero=True, minutes=cfg.max_minutes, eval_every=cfg.eval_every)
    if cfg.devices > jax.local_device_count():  # this process's (each process's, distributed)
        raise ValueError(f"--devices {cfg.devices}: only {jax.local_device_count()} device(s) "
                         "visible")


def load_run(run_dir: Path) -> tuple[RunConfig, Teacher, TrainState, TrackingEnv]:
    """Rebuild a run's env and teacher and restore its newest checkpoint.

    Only the checkpointed parts of the returned state (``checkpoint_tree``: parameters,
    normalisers, sampler, iteration, ...) hold arrays; the rest (env states) are the
    ``jax.ShapeDtypeStruct``s of a template made with ``jax.eval_shape``, so loading compiles
    nothing.
    """
    cfg = run_config_from_dict(json.loads((run_dir / "config.json").read_text()))
    env = build_env(cfg)
    teacher = make_train(dataclasses.replace(cfg.teacher, num_envs=cfg.teacher.num_minibatches),
                         env)
    template = jax.eval_shape(teacher.init, jax.random.PRNGKey(cfg.seed), cfg.hyper, env)
    state = restore_latest(run_dir / "checkpoints", template)
    if state is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint to evaluate")
    return cfg, teacher, state, env


def train(cfg: RunConfig, run_dir: Path, resume: bool = False, log: Log = print) -> TrainState:
    """Train (or continue) a teacher into ``run_dir``; returns the final state."""
    run_dir = Path(run_dir)
    check_out_dir(run_dir, "teacher", resume)
    config_path = run_dir / "config.json"
    if resume and config_path.exists():
        saved = dataclasses.replace(run_config_from_dict(json.loads(config_path.read_text())),
                                    total_steps=cfg.total_steps, max_minutes=cfg.max_minutes,
                                    eval_every=cfg.eval_every, devices=cfg.devices)
        cfg = resume_config(saved, cfg, run_config_to_dict, log)
    check_run_config(cfg)
    env = build_env(cfg)
    teacher = make_train(cfg.teacher, env)
    cfg = dataclasses.replace(cfg, teacher=teacher.cfg)
    hyper = cfg.hyper
    t0 = time.time()
    key = jax.random.PRNGKey(cfg.seed)
    update = jax.jit(teacher.update, donate_argnums=(0,))
    parallel = cfg.devices > 1 or distributed.multi_process()
    # The update (the big program) compiles in a worker thread while init compiles here.
    compiling = (compile_in_background(update, jax.eval_shape(teacher.init, key, hyper, env),
                                       hyper, env) if not parallel else None)
    state = jax.jit(teacher.init)(key, hyper, env)
    ckpt_dir = (run_dir / "checkpoints").resolve()
    resumed = None
    if resume:
        restored = restore_latest(ckpt_dir, state, log, set_aside=True)
        if restored is not None:
            state = restored
            log(f"resumed from iteration {int(state.iteration)}")
        resumed = int(state.iteration)  # 0 without a checkpoint: earlier rows are dropped
    train_env = env  # what the update reads; the evaluator keeps the one-device env
    if parallel:
        from ghost_jax.teacher.parallel import make_mesh, replicate, shard_train_state

        mesh = make_mesh(cfg.devices)
        state, train_env = shard_train_state(state, mesh), replicate(env, mesh)
    run_dir.mkdir(parents=True, exist_ok=True)  # every check passed: the run exists from here
    if distributed.is_primary():
        config_path.write_text(json.dumps(run_config_to_dict(cfg), indent=1))
    if compiling is not None:
        update = compiling.result()
    per_update = cfg.teacher.iterations_per_update
    first = int(state.iteration) // per_update
    total = cfg.num_updates()
    evaluator, result = None, None
    if cfg.eval_every is not None:
        evaluator = teacher_evaluator(env, teacher)
    options = ocp.CheckpointManagerOptions(max_to_keep=cfg.keep)
    with ocp.CheckpointManager(ckpt_dir, options=options) as mgr, RunLog(
            run_dir, "teacher", total, first, resume, checkpoint_every=cfg.checkpoint_every,
            max_minutes=cfg.max_minutes, t0=t0, log=log, resumed_iteration=resumed) as run_log:
        pending = None  # an update's result before its parameters are checked
        try:
            for u in range(first, total):
                tu = time.time()
                pending, metrics = update(state, hyper, train_env)  # donates state's buffers
                if not bool(params_finite(pending)):
                    raise NonFiniteParams(
                        f"parameters became non-finite at update {u}; newest checkpoint kept")
                state, pending = pending, None
                finished = time.time()
                if evaluator is not None and u == first:  # off the critical path: the update's
                    evaluator.start_compile(_policy_params(state))  # compile is done, GPU busy
                iteration = int(state.iteration)
                stop = distributed.any_process(run_log.out_of_time())  # all stop together
                result = None
                if evaluator is not None and (stop or u + 1 == total or (
                        cfg.eval_every and (u + 1) % cfg.eval_every == 0)):
                    result = evaluator(_policy_params(state))
                run_log.log_update(distributed.host_local(metrics), iteration=iteration,
                                   steps_per_iteration=cfg.teacher.steps_per_iteration,
                                   iterations=per_update, started=tu, finished=finished,
                                   shown=(("fail", "episode/failure_rate", ".2f"),
                                          ("reward", "train/reward", ".2f"),
                                          ("success", "eval/success", ".2f")),
                                   extra=eval_row(result) if evaluator is not None else None)
                # Ctrl-C in one process: all save and stop
                run_log.interrupted = distributed.any_process(run_log.interrupted)
                if run_log.save_or_stop(mgr, u, iteration, checkpoint_tree(state), stop):
                    break
        except KeyboardInterrupt:  # a second Ctrl-C, or one outside the loop's deferral
            run_log.save_last(mgr, (pending, state), lambda t: bool(params_finite(t)),
                              checkpoint_tree)
            raise
        mgr.wait_until_finished()
    if run_log.interrupted:  # Ctrl-C: saved after the update it came in; stop like one
        raise KeyboardInterrupt
    if evaluator is not None:  # the final result (also for a call that had nothing left to do)
        if result is None:
            result = evaluator(_policy_params(state))
        iteration = int(state.iteration)
        if distributed.is_primary():
            write_eval(run_dir, result, iteration, iteration * cfg.teacher.steps_per_iteration)
    return state


def teacher_evaluator(env: TrackingEnv, teacher: Teacher) -> Evaluator:
    """MJX evaluation of every clip of ``env`` by the teacher's deterministic policy, called
    with (network params, actor normaliser)."""
    return Evaluator(env, lambda p, obs: teacher.policy(p[0], p[1], obs))


def _policy_params(state: TrainState) -> tuple:
    """What ``Teacher.policy`` reads besides the observation: (network params, actor normaliser)."""
    return distributed.host_local((state.ppo.params, state.actor_norm))  # one device's copy
