"""The diffusion student: cosine schedule, adaLN denoiser, DDIM sampler, distillation losses."""

from ghost_jax.student.denoiser import (
    AdaLNDenoiser,
    DiffusionStudent,
    LatentMLP,
    TimestepEmbed,
    student_condition,
    timestep_embedding,
)
from ghost_jax.student.losses import diffusion_loss, mlp_student_loss
from ghost_jax.student.mlp_student import MLPStudent
from ghost_jax.student.sampler import ddim_sample, ddim_step, ddim_timesteps
from ghost_jax.student.schedule import (
    DiffusionSchedule,
    cosine_schedule,
    predict_eps_from_x0,
    predict_x0_from_eps,
    q_sample,
    schedule_from_alphas_cumprod,
)

__all__ = [
    "AdaLNDenoiser",
    "DiffusionSchedule",
    "DiffusionStudent",
    "LatentMLP",
    "MLPStudent",
    "TimestepEmbed",
    "cosine_schedule",
    "ddim_sample",
    "ddim_step",
    "ddim_timesteps",
    "diffusion_loss",
    "mlp_student_loss",
    "predict_eps_from_x0",
    "predict_x0_from_eps",
    "q_sample",
    "schedule_from_alphas_cumprod",
    "student_condition",
    "timestep_embedding",
]
