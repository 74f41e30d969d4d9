"""``ghost-jax train skills ...`` and ``ghost-jax train hlc ...`` (LaCoLoco)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from ghost_jax.skills.hlc_run import HlcRunConfig
    from ghost_jax.skills.run import SkillRunConfig


@dataclasses.dataclass(frozen=True)
class TrainSkills:
    """Train a latent-skill policy (ASE + DRAIL/GAN discriminator + vMF encoder, CaT) in MJX."""

    out: Path
    """Run directory (config, checkpoints, metrics.csv, TensorBoard)."""
    motions: tuple[str, ...] = ()
    """Motion files (CSV, npz, pkl) the discriminator learns as expert data; empty: built-in."""
    fps: float | None = None
    """Frame rate of motion files that carry none (G1 CSVs: 60 for g1_moves)."""
    discriminator: Literal["drail", "gan"] = "drail"
    cat: bool = True
    """CaT: hard foot-force constraint (1.5x body weight) on both rewards (--no-cat: off)."""
    num_envs: int = 4096
    rollout_steps: int = 32
    num_epochs: int = 6
    num_minibatches: int = 8
    iterations_per_update: int = 10
    disc_batch: int = 4096
    """Agent (and expert) transitions per discriminator step."""
    latent_size: int = 7
    hidden: tuple[int, ...] = (512, 256, 128)
    """Actor and critic trunk widths."""
    disc_hidden: tuple[int, ...] = (256, 256, 256, 256)
    encoder_hidden: tuple[int, ...] = (1024, 1024, 512)
    replay: int = 200_000
    """Agent replay buffer of the discriminator (transitions)."""
    domain_randomization: bool = True
    episode_seconds: float = 10.0
    steps: int = 100_000_000
    """Total environment steps (rounded up to whole updates)."""
    hyper: tuple[str, ...] = ()
    """Traced hyperparameters as KEY=VALUE, e.g. ppo.lr=2e-5 task.constraints.foot_force_factor=2"""
    seed: int = 0
    checkpoint_every: int = 5
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False


@dataclasses.dataclass(frozen=True)
class TrainHlc:
    """Train a high-level controller that steers a frozen skill run at 10 Hz."""

    out: Path
    skills: Path
    """The skill run to steer (its newest checkpoint)."""
    task: Literal["reach", "heading"] = "reach"
    cat: bool = False
    """CaT on the foot-force constraint (soft form) in the high-level training too."""
    num_envs: int = 4096
    rollout_steps: int = 32
    num_epochs: int = 5
    num_minibatches: int = 4
    iterations_per_update: int = 10
    hidden: tuple[int, ...] = (1024, 512)
    steps: int = 50_000_000
    hyper: tuple[str, ...] = ()
    """Traced hyperparameters as KEY=VALUE (the teacher's: ppo.lr=1e-4, cat_p_final=[...])."""
    seed: int = 0
    checkpoint_every: int = 5
    minutes: float | None = None
    resume: bool = False


def skill_run_config(cmd: TrainSkills) -> SkillRunConfig:
    """The ``SkillRunConfig`` that ``cmd`` asks for (bad values raise ``ValueError``)."""
    from ghost_jax import settings
    from ghost_jax.envs.config import TrackingConfig
    from ghost_jax.skills.drail import DrailConfig
    from ghost_jax.skills.encoder import EncoderConfig
    from ghost_jax.skills.env import SkillEnvConfig
    from ghost_jax.skills.policy import SkillNetworkConfig
    from ghost_jax.skills.run import SkillRunConfig
    from ghost_jax.skills.train import SkillHyper, SkillTrainConfig
    from ghost_jax.skills.update import SkillUpdateConfig

    train = SkillTrainConfig(
        num_envs=cmd.num_envs, rollout_steps=cmd.rollout_steps, num_epochs=cmd.num_epochs,
        num_minibatches=cmd.num_minibatches, iterations_per_update=cmd.iterations_per_update,
        network=SkillNetworkConfig(latent_size=cmd.latent_size, actor_hidden=cmd.hidden,
                                   critic_hidden=cmd.hidden),
        discriminator=cmd.discriminator, drail=DrailConfig(hidden=cmd.disc_hidden),
        encoder=EncoderConfig(hidden=cmd.encoder_hidden, latent_size=cmd.latent_size),
        update=SkillUpdateConfig(replay_capacity=cmd.replay), cat=cmd.cat,
        disc_batch=cmd.disc_batch)
    return SkillRunConfig(
        train=train, env=TrackingConfig(domain_randomization=cmd.domain_randomization,
                           episode_seconds=cmd.episode_seconds),
        skill_env=SkillEnvConfig(latent_size=cmd.latent_size),
        hyper=settings.with_overrides(SkillHyper(), cmd.hyper), motions=cmd.motions,
        motion_fps=cmd.fps, seed=cmd.seed, total_steps=cmd.steps,
        checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes)


def hlc_run_config(cmd: TrainHlc) -> HlcRunConfig:
    """The ``HlcRunConfig`` that ``cmd`` asks for."""
    from ghost_jax import settings
    from ghost_jax.skills.hlc import HlcConfig
    from ghost_jax.skills.hlc_run import HLC_NETWORK, HlcRunConfig, default_hyper
    from ghost_jax.teacher.train import TeacherConfig

    teacher = TeacherConfig(
        num_envs=cmd.num_envs, rollout_steps=cmd.rollout_steps, num_epochs=cmd.num_epochs,
        num_minibatches=cmd.num_minibatches, iterations_per_update=cmd.iterations_per_update,
        network=dataclasses.replace(HLC_NETWORK, actor_hidden=cmd.hidden,
                                    critic_hidden=cmd.hidden),
        num_bins=1, cat=cmd.cat)
    return HlcRunConfig(skills=str(cmd.skills), hlc=HlcConfig(task=cmd.task), teacher=teacher,
                        hyper=settings.with_overrides(default_hyper(), cmd.hyper),
                        seed=cmd.seed, total_steps=cmd.steps,
                        checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes)


def run_train_skills(cmd: TrainSkills) -> int:
    from ghost_jax.skills.run import train_skills

    train_skills(skill_run_config(cmd), cmd.out, resume=cmd.resume)
    print(f"skill run in {cmd.out}")
    return 0


def run_train_hlc(cmd: TrainHlc) -> int:
    from ghost_jax.skills.hlc_run import train_hlc

    train_hlc(hlc_run_config(cmd), cmd.out, resume=cmd.resume)
    print(f"hlc run in {cmd.out}")
    return 0
