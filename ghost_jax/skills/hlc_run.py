"""High-level controller runs: PPO (the teacher's learner) on ``HlcEnv`` over a frozen skill run.

``config.json`` is ``{"kind": "hlc", **HlcRunConfig}``; ``skills`` names the skill run whose
newest checkpoint is the frozen low-level policy (``skills/loop.py`` has the rest). The policy
is LaCoLoco's: an MLP [1024, 512] to a ∈ R^d with log σ = −2.3. With ``teacher.cat`` the
teacher's CaT runs on the env's constraint columns; only the foot-force column has a p_max
(``hyper.cat_p_final``), so it is LaCoLoco's foot-force constraint, applied as CaT's soft form.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from ghost_jax import settings
from ghost_jax.nets.actor_critic import NetworkConfig
from ghost_jax.rl.ppo_loss import PPOHyper
from ghost_jax.runs import Log, expect_kind
from ghost_jax.skills.env import SkillEnv
from ghost_jax.skills.hlc import HlcConfig, HlcEnv, make_hlc_env
from ghost_jax.skills.loop import Budget, LoopParts, call_config, config_from_dict, run_loop
from ghost_jax.skills.run import load_skills
from ghost_jax.skills.train import SkillTrainer, SkillTrainState
from ghost_jax.teacher.loop import checkpoint_tree
from ghost_jax.teacher.train import (
    Teacher,
    TeacherConfig,
    TeacherHyper,
    TrainState,
    make_train,
    params_finite,
)

KIND = "hlc"

HLC_NETWORK = NetworkConfig(kind="mlp", actor_hidden=(1024, 512), critic_hidden=(1024, 512),
                            activation="relu", init_log_std=-2.3)


def default_teacher() -> TeacherConfig:
    return TeacherConfig(num_envs=4096, rollout_steps=32, num_epochs=5, num_minibatches=4,
                         network=HLC_NETWORK, num_bins=1)


def default_hyper() -> TeacherHyper:
    return TeacherHyper(ppo=PPOHyper(lr=1e-4, entropy_coef=0.0), cat_p_final=(0.1, 0.0, 0.0))


@dataclasses.dataclass(frozen=True)
class HlcRunConfig:
    """What a high-level run is made of (``config.json``)."""

    skills: str = ""
    hlc: HlcConfig = dataclasses.field(default_factory=HlcConfig)
    teacher: TeacherConfig = dataclasses.field(default_factory=default_teacher)
    hyper: TeacherHyper = dataclasses.field(default_factory=default_hyper)
    seed: int = 0
    total_steps: int = 1_000_000
    checkpoint_every: int = 5
    keep: int = 3
    max_minutes: float | None = None


def run_config_to_dict(cfg: HlcRunConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def run_config_from_dict(d: dict) -> HlcRunConfig:
    d = {k: v for k, v in d.items() if k != "kind"}
    hyper = settings.from_dict(default_hyper(), d.pop("hyper", {}), "hyper")
    return dataclasses.replace(config_from_dict(HlcRunConfig(), d), hyper=hyper)


def build_hlc_env(cfg: HlcRunConfig, skill_env: SkillEnv | None = None) -> HlcEnv:
    """The run's env: its skill run's env and frozen policy (``skill_env``: a prebuilt one)."""
    if not cfg.skills:
        raise ValueError("an hlc run needs --skills, the skill run to steer")
    _, trainer, state, env = load_skills(Path(cfg.skills), skill_env)
    return frozen_hlc_env(env, trainer, state, cfg.hlc)


def frozen_hlc_env(env: SkillEnv, trainer: SkillTrainer, state: SkillTrainState,
                   cfg: HlcConfig) -> HlcEnv:
    """``HlcEnv`` over ``env`` steering the skill policy of ``state`` (``trainer``'s)."""
    return make_hlc_env(env, trainer.network, state.ppo.params, state.actor_norm,
                        trainer.cfg.normalize_obs, cfg)


def loop_parts(teacher: Teacher) -> LoopParts:
    c = teacher.cfg
    return LoopParts(teacher.init, teacher.update, checkpoint_tree, params_finite,
                     c.steps_per_iteration, c.iterations_per_update,
                     (("reward", "train/reward", ".2f"),
                      ("err cm", "episode/reach_error_cm", ".1f"),
                      ("level", "env/reach/level", ".2f")))


def train_hlc(cfg: HlcRunConfig, run_dir: Path, resume: bool = False, log: Log = print,
              env: HlcEnv | None = None) -> TrainState:
    """Train (or continue) a high-level controller into ``run_dir``."""
    run_dir = Path(run_dir)
    cfg = call_config(run_dir, cfg, resume, KIND, run_config_to_dict, run_config_from_dict, log)
    env = build_hlc_env(cfg) if env is None else env
    teacher = make_train(cfg.teacher, env)
    budget = Budget(cfg.total_steps, cfg.checkpoint_every, cfg.keep, cfg.max_minutes)
    return run_loop(run_dir, KIND, run_config_to_dict(cfg), loop_parts(teacher), env, cfg.hyper,
                    cfg.seed, budget, resume, log)


def read_hlc_config(run_dir: Path) -> HlcRunConfig:
    return run_config_from_dict(expect_kind(run_dir, KIND))
