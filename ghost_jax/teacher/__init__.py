"""PPO-teacher building blocks: causal adaptive start-frame sampling and CaT constraints.

``adaptive_sampling`` is exported as a module (``adaptive_sampling.update``, ``.start_probs``;
the env draws the start from those probabilities: ``TrackingEnv.sample_start``).
"""

from ghost_jax.teacher import adaptive_sampling
from ghost_jax.teacher.adaptive_sampling import SamplerParams, SamplerState, init_sampler
from ghost_jax.teacher.cat import (
    CaTState,
    cat_reward,
    cat_update,
    foot_force_violation,
    init_cat,
    limit_violation,
    p_max_schedule,
    soft_p_max_schedule,
)

__all__ = [
    "CaTState",
    "SamplerParams",
    "SamplerState",
    "adaptive_sampling",
    "cat_reward",
    "cat_update",
    "foot_force_violation",
    "init_cat",
    "init_sampler",
    "limit_violation",
    "p_max_schedule",
    "soft_p_max_schedule",
]
