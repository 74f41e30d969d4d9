"""Skill runs: the low-level skill policy trained on a motion library, kept in a run directory.

``config.json`` is ``{"kind": "skills", **SkillRunConfig}`` (``skills/loop.py`` has the rest of
the layout). ``load_skills`` rebuilds a run's env and trainer and restores its newest
checkpoint: the frozen skill policy a high-level controller steers.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax

from ghost_jax import settings
from ghost_jax.envs.config import TrackingConfig
from ghost_jax.runs import Log, expect_kind
from ghost_jax.skills.env import SkillEnv, SkillEnvConfig, build_skill_env
from ghost_jax.skills.loop import Budget, LoopParts, call_config, config_from_dict, restore
from ghost_jax.skills.loop import run_loop as _run_loop
from ghost_jax.skills.train import (
    SkillHyper,
    SkillTrainConfig,
    SkillTrainer,
    SkillTrainState,
    checkpoint_tree,
    make_train,
    params_finite,
)

KIND = "skills"


@dataclasses.dataclass(frozen=True)
class SkillRunConfig:
    """What a skill run is made of (``config.json``).

    Attributes:
      train: the learner (sizes, networks, discriminator, CaT).
      env: the robot's tracking config (control rate, DR, physics); skill_env the task's.
      hyper: traced PPO and task parameters.
      motions, motion_fps: the motion library (built-in clips when empty).
      total_steps, checkpoint_every, keep, max_minutes: the schedule (``loop.Budget``).
    """

    train: SkillTrainConfig = dataclasses.field(default_factory=SkillTrainConfig)
    env: TrackingConfig = TrackingConfig(episode_seconds=10.0)
    skill_env: SkillEnvConfig = dataclasses.field(default_factory=SkillEnvConfig)
    hyper: SkillHyper = dataclasses.field(default_factory=SkillHyper)
    motions: tuple[str, ...] = ()
    motion_fps: float | None = None
    robot: str = "g1"
    seed: int = 0
    total_steps: int = 1_000_000
    checkpoint_every: int = 5
    keep: int = 3
    max_minutes: float | None = None

    def budget(self) -> Budget:
        return Budget(self.total_steps, self.checkpoint_every, self.keep, self.max_minutes)


def run_config_to_dict(cfg: SkillRunConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def run_config_from_dict(d: dict) -> SkillRunConfig:
    d = {k: v for k, v in d.items() if k != "kind"}
    hyper = settings.from_dict(SkillHyper(), d.pop("hyper", {}), "hyper")
    return dataclasses.replace(config_from_dict(SkillRunConfig(), d), hyper=hyper)


def build_env(cfg: SkillRunConfig) -> SkillEnv:
    """The run's skill env on its clips."""
    return build_skill_env(cfg.robot, cfg.motions, cfg.motion_fps, cfg.env, cfg.skill_env,
                           num_envs=cfg.train.num_envs)


def loop_parts(trainer: SkillTrainer) -> LoopParts:
    c = trainer.cfg
    return LoopParts(trainer.init, trainer.update, checkpoint_tree, params_finite,
                     c.steps_per_iteration, c.iterations_per_update,
                     (("disc", "reward/disc", ".2f"), ("enc", "reward/enc", ".2f"),
                      ("len", "episode/length", ".0f")))


def train_skills(cfg: SkillRunConfig, run_dir: Path, resume: bool = False, log: Log = print,
                 env: SkillEnv | None = None) -> SkillTrainState:
    """Train (or continue) a skill policy into ``run_dir``; ``env``: a prebuilt env (tests)."""
    run_dir = Path(run_dir)
    cfg = call_config(run_dir, cfg, resume, KIND, run_config_to_dict, run_config_from_dict, log)
    env = build_env(cfg) if env is None else env
    trainer = make_train(cfg.train, env)
    return _run_loop(run_dir, KIND, run_config_to_dict(cfg), loop_parts(trainer), env,
                     cfg.hyper, cfg.seed, cfg.budget(), resume, log)


def load_skills(run_dir: Path, env: SkillEnv | None = None
                ) -> tuple[SkillRunConfig, SkillTrainer, SkillTrainState, SkillEnv]:
    """A skill run's config, trainer, newest checkpoint and env (``env``: a prebuilt one).

    Only the checkpointed parts of the state hold arrays (the env states are shapes), so
    loading compiles nothing.
    """
    cfg = run_config_from_dict(expect_kind(run_dir, KIND))
    env = build_env(cfg) if env is None else env
    trainer = make_train(cfg.train, env)
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(cfg.seed), cfg.hyper, env)
    state = restore(Path(run_dir) / "checkpoints", template, loop_parts(trainer), print)
    if state is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint of a skill policy")
    return cfg, trainer, state, env
