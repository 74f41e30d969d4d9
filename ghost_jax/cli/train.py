"""``ghost-jax train teacher ...`` and ``ghost-jax eval RUN_DIR ...``."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import tyro

if TYPE_CHECKING:
    from ghost_jax.distributed import DistributedConfig
    from ghost_jax.teacher.loop import RunConfig


@dataclasses.dataclass(frozen=True)
class TrainTeacher:
    """Train a PPO tracking teacher (MLP, MoE or ΔMoE actor) in MJX."""

    out: Path
    """Run directory (config, checkpoints, metrics.csv, TensorBoard)."""
    motions: tuple[str, ...] = ()
    """Motion files (CSV, npz, pkl); empty: the built-in set."""
    fps: float | None = None
    """Frame rate of motion files that carry none (G1 CSVs: 60 for g1_moves)."""
    network: Literal["mlp", "moe", "dmoe"] = "dmoe"
    dmoe_groups: Literal["reference", "perform"] = "reference"
    """ΔMoE condition groups over the actor observation (expert 1 sees proprioception only):
    reference (+ reference joints, + reference anchor) or perform (RoboPerform: + content, the
    reference pose; + style, the reference joint velocities)."""
    num_envs: int = 4096
    steps: int = 50_000_000
    """Total environment steps (rounded up to whole updates)."""
    rollout_steps: int = 24
    iterations_per_update: int = 10
    hidden: tuple[int, ...] = (512, 256, 128)
    init_std: float = 1.0
    """Initial std of the Gaussian policy, in action units (RoboGhost / rsl_rl: 1.0)."""
    num_epochs: int = 5
    num_minibatches: int | None = None
    """SGD minibatches per epoch (default: 4, or 1 below 4 envs)."""
    num_bins: int = 20
    hyper: tuple[str, ...] = ()
    """Traced hyperparameters as KEY=VALUE (JSON values), saved in config.json, e.g.
    ppo.lr=3e-4 ppo.entropy_coef=0.01 task.reward.body_pos_sigma=0.25
    task.randomization.friction=[0.5,1.2]; an unknown key is refused with the keys beside it
    (README: "Hyperparameters and sweeps")."""
    devices: int = 1
    """Data-parallel over this many local devices (envs split, parameters replicated)."""
    cat: bool = False
    """Constraints as Terminations (foot force, joint velocity, torque) as soft dones."""
    physics: Literal["jax", "warp"] = "jax"
    """MJX implementation: jax (any device) or warp (MJX-Warp, needs warp-lang; one device)."""
    seed: int = 0
    checkpoint_every: int = 5
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False
    evaluate: bool = True
    """Evaluate every clip in MJX after training (writes eval.json)."""
    eval_every: int = 10
    """Also evaluate every N updates (eval/success etc. in metrics.csv; 0: at the end only)."""
    coordinator: str | None = None
    """Multi-process run (jax.distributed; README "Several GPUs and hosts"): HOST:PORT of
    process 0's coordinator, the same for every process (env JAX_COORDINATOR_ADDRESS)."""
    num_processes: int | None = None
    """Processes in the multi-process run (env JAX_NUM_PROCESSES; SLURM: its task count)."""
    process_id: int | None = None
    """This process's rank, 0 .. N-1; 0 writes the logs (env JAX_PROCESS_ID; SLURM_PROCID)."""
    distributed: bool = False
    """Join a multi-process run that the cluster's environment describes (SLURM, Open MPI)."""
    join_timeout: int = 300
    """Seconds to wait for every process to join a multi-process run."""
    heartbeat_timeout: int = 100
    """Seconds after a process of a multi-process run stops answering until the rest stop."""


@dataclasses.dataclass(frozen=True)
class Eval:
    """Evaluate a teacher or student run's newest checkpoint on its clips (or --motions) in MJX."""

    run_dir: Annotated[Path, tyro.conf.Positional]
    motions: tuple[str, ...] = ()
    """Motions to evaluate instead of the run's (written to eval_<tag>.json, not eval.json)."""
    fps: float | None = None
    """Frame rate of --motions files that carry none (default: the run's --fps)."""
    json: bool = False


@dataclasses.dataclass(frozen=True)
class TrainSweep(TrainTeacher):
    """Train a grid of traced hyperparameters x seeds as one vmapped program; each member a run.

    Every member is checkpointed and evaluated (unless --no-evaluate) once, after the last
    update (--checkpoint-every and --eval-every do not apply; --resume, --minutes and --devices
    are refused).
    """

    grid: tuple[str, ...] = ()
    """Swept settings as KEY=[V1,V2,...] (JSON lists), e.g. ppo.lr=[1e-3,3e-4]
    task.reward.body_pos_sigma=[0.2,0.3]; members are their product x --seeds."""
    seeds: int = 1
    """Seeds per grid point (--seed, --seed + 1, ...)."""


TrainCommand = Annotated[TrainTeacher, tyro.conf.subcommand("teacher")]


def run_config(cmd: TrainTeacher) -> RunConfig:
    """The ``loop.RunConfig`` that ``cmd`` asks for (bad flag values raise ``ValueError``)."""
    from ghost_jax import settings
    from ghost_jax.nets.actor_critic import NetworkConfig
    from ghost_jax.teacher import loop
    from ghost_jax.teacher.train import TeacherConfig, TeacherHyper

    minibatches = cmd.num_minibatches
    if cmd.init_std <= 0 or cmd.num_epochs < 1 or (minibatches is not None and minibatches < 1):
        raise ValueError("--init-std must be > 0, --num-epochs and --num-minibatches >= 1")
    num_minibatches = minibatches if minibatches is not None else (4 if cmd.num_envs >= 4 else 1)
    teacher = TeacherConfig(
        num_envs=cmd.num_envs, rollout_steps=cmd.rollout_steps, num_epochs=cmd.num_epochs,
        num_minibatches=num_minibatches, iterations_per_update=cmd.iterations_per_update,
        network=NetworkConfig(kind="mlp" if cmd.network == "dmoe" else cmd.network,
                              actor_hidden=cmd.hidden, critic_hidden=cmd.hidden,
                              init_log_std=math.log(cmd.init_std),
                              dmoe_layout=cmd.dmoe_groups),
        num_bins=cmd.num_bins, cat=cmd.cat,
    )
    from ghost_jax.envs.config import TrackingConfig

    cfg = loop.RunConfig(teacher=teacher, env=TrackingConfig(physics_impl=cmd.physics),
                         hyper=settings.with_overrides(TeacherHyper(), cmd.hyper),
                         motions=cmd.motions, motion_fps=cmd.fps,
                         seed=cmd.seed, total_steps=cmd.steps,
                         checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes,
                         eval_every=cmd.eval_every if cmd.evaluate else None,
                         devices=cmd.devices)
    return _with_dmoe(cfg) if cmd.network == "dmoe" else cfg


def distributed_config(cmd: TrainTeacher) -> DistributedConfig:
    """The multi-process settings of ``cmd`` (``.active`` False: a one-process run)."""
    from ghost_jax.distributed import DistributedConfig

    return DistributedConfig(
        coordinator=cmd.coordinator, num_processes=cmd.num_processes, process_id=cmd.process_id,
        enabled=cmd.distributed, init_timeout_s=cmd.join_timeout,
        heartbeat_timeout_s=cmd.heartbeat_timeout).resolve()


def run_train(cmd: TrainTeacher) -> int:
    from ghost_jax import distributed

    dist = distributed_config(cmd)
    if dist.active:  # before anything touches a device
        distributed.initialize(dist)
    from ghost_jax.teacher import loop

    loop.train(run_config(cmd), cmd.out, resume=cmd.resume)
    if not distributed.is_primary():
        return 0
    print(f"run directory: {cmd.out} (config.json, checkpoints/, metrics.csv, tb/)")
    if cmd.evaluate:  # the loop evaluated after its last update
        from ghost_jax.eval.report import result_lines

        result = json.loads((cmd.out / "eval.json").read_text())
        print("\n".join(result_lines(result, where=f"eval.json in {cmd.out}")))
    return 0


def run_train_sweep(cmd: TrainSweep) -> int:
    from ghost_jax.teacher.sweep import parse_grid, run_sweep

    per_run = {"--resume": cmd.resume, "--minutes": cmd.minutes is not None,
               "--devices": cmd.devices != 1,
               "multi-process (--coordinator etc.)": distributed_config(cmd).active}
    if any(per_run.values()):
        raise ValueError(f"{', '.join(k for k, v in per_run.items() if v)}: not for sweeps "
                         "(resume a member's run directory with train teacher --resume)")
    record = run_sweep(run_config(cmd), parse_grid(cmd.grid), cmd.seeds, cmd.out,
                       evaluate=cmd.evaluate)
    for m in record["members"]:
        ev, at = m["eval"], m["diverged_at"]
        print(f"{m['run_dir']}  seed {m['seed']}  {json.dumps(m['overrides'])}"
              + (f"  success {ev['success']:.2f}  E_mpkpe {ev['e_mpkpe']:.3f} m" if ev else "")
              + (f"  diverged at update {at}" if at is not None else ""))
    print(f"sweep: {cmd.out / 'sweep.json'} (each member a teacher run directory)")
    return 0


def _with_dmoe(cfg):
    """ΔMoE needs the env's observation layout for its condition groups."""
    from ghost_jax.teacher import loop
    from ghost_jax.teacher.train import dmoe_groups

    env = loop.build_env(cfg)
    net = dataclasses.replace(cfg.teacher.network, kind="dmoe",
                              condition_groups=dmoe_groups(env, cfg.teacher.network.dmoe_layout))
    return dataclasses.replace(cfg, teacher=dataclasses.replace(cfg.teacher, network=net))


def run_eval(cmd: Eval) -> int:
    import jax

    from ghost_jax.eval.mjx_eval import evaluate
    from ghost_jax.eval.report import result_lines
    from ghost_jax.runs import eval_file_name, read_run_config, run_kind, write_eval
    from ghost_jax.teacher import loop

    if run_kind(read_run_config(cmd.run_dir)) == "student":
        from ghost_jax.cli import student

        return student.run_eval_student(student.EvalStudent(cmd.run_dir, cmd.motions,
                                                            cmd.fps, json=cmd.json))
    cfg, teacher, state, env = loop.load_run(cmd.run_dir)
    if cmd.motions:
        fps = cmd.fps if cmd.fps is not None else cfg.motion_fps
        env = loop.build_env(dataclasses.replace(cfg, motion_fps=fps), cmd.motions)

    def policy(obs: jax.Array) -> jax.Array:
        return teacher.policy(state.ppo.params, state.actor_norm, obs)

    iteration = int(state.iteration)
    name = eval_file_name(cmd.motions)
    result = write_eval(cmd.run_dir, evaluate(env, policy), iteration,
                        iteration * cfg.teacher.steps_per_iteration, name)
    if cmd.json:
        print(json.dumps(result, indent=1))
    else:
        print("\n".join(result_lines(result, where=f"{name} in {cmd.run_dir}")))
    return 0
