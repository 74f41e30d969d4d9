"""LaCoLoco skill learning (ASE + DRAIL + CaT): discriminators, skill latents, vMF encoder,
the style actor-critic and its PPO step, skill-frame features, and the skill reward /
discriminator-encoder update."""

from ghost_jax.skills.disc_common import (
    Discriminator,
    DiscriminatorConfigError,
    reward_from_logit,
    transition_features,
)
from ghost_jax.skills.discriminators import DiscriminatorConfig, make_discriminator
from ghost_jax.skills.drail import DrailConfig, make_drail
from ghost_jax.skills.encoder import (
    EncoderConfig,
    VmfEncoder,
    diversity_loss,
    encoder_loss,
    encoder_reward,
    make_encoder,
)
from ghost_jax.skills.features import (
    RunningNorm,
    expert_transitions,
    init_norm,
    motion_skill_frame,
    normalize_features,
    robot_skill_frame,
    skill_frame,
    skill_frame_size,
    update_norm,
)
from ghost_jax.skills.gan import GanConfig, make_gan
from ghost_jax.skills.latent import (
    LatentState,
    epsilon_greedy_actions,
    init_latents,
    sample_latents,
    step_latents,
    stochastic_action_probs,
)
from ghost_jax.skills.policy import (
    SkillNetworkConfig,
    make_skill_actor_critic,
    policy_diversity_loss,
    with_latent,
)
from ghost_jax.skills.ppo import skill_ppo_loss, skill_sgd_step
from ghost_jax.skills.replay import ReplayBuffer, init_replay, replay_insert, replay_sample
from ghost_jax.skills.update import (
    SkillLearner,
    SkillLearnerState,
    SkillRewardConfig,
    SkillUpdateConfig,
    foot_force_termination,
    make_skill_learner,
    skill_reward,
)

__all__ = [
    "Discriminator",
    "DiscriminatorConfig",
    "DiscriminatorConfigError",
    "DrailConfig",
    "EncoderConfig",
    "GanConfig",
    "LatentState",
    "ReplayBuffer",
    "RunningNorm",
    "SkillLearner",
    "SkillLearnerState",
    "SkillNetworkConfig",
    "SkillRewardConfig",
    "SkillUpdateConfig",
    "VmfEncoder",
    "diversity_loss",
    "encoder_loss",
    "encoder_reward",
    "epsilon_greedy_actions",
    "expert_transitions",
    "foot_force_termination",
    "init_latents",
    "init_norm",
    "init_replay",
    "make_discriminator",
    "make_drail",
    "make_encoder",
    "make_gan",
    "make_skill_actor_critic",
    "make_skill_learner",
    "motion_skill_frame",
    "normalize_features",
    "policy_diversity_loss",
    "replay_insert",
    "replay_sample",
    "reward_from_logit",
    "robot_skill_frame",
    "sample_latents",
    "skill_frame",
    "skill_frame_size",
    "skill_ppo_loss",
    "skill_reward",
    "skill_sgd_step",
    "step_latents",
    "stochastic_action_probs",
    "transition_features",
    "update_norm",
    "with_latent",
]
