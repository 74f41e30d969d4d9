"""LaCoLoco skill learning (ASE + DRAIL + CaT): discriminators, skill latents, vMF encoder,
the style actor-critic, and the skill reward / discriminator-encoder update."""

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
    "foot_force_termination",
    "init_latents",
    "init_replay",
    "make_discriminator",
    "make_drail",
    "make_encoder",
    "make_gan",
    "make_skill_actor_critic",
    "make_skill_learner",
    "policy_diversity_loss",
    "replay_insert",
    "replay_sample",
    "reward_from_logit",
    "sample_latents",
    "skill_reward",
    "step_latents",
    "stochastic_action_probs",
    "transition_features",
    "with_latent",
]
