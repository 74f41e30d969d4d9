"""Build a discriminator from its config: DRAIL (diffusion) or the ASE GAN, one interface.

Both live in ``ghost_jax.skills`` rather than ``ghost_jax.nets``: DRAIL leans on the student's
diffusion schedule (``ghost_jax.student.schedule``), and ``nets/`` sits below ``student/``.
"""

from __future__ import annotations

from ghost_jax.skills.disc_common import Discriminator, DiscriminatorConfigError
from ghost_jax.skills.drail import DrailConfig, make_drail
from ghost_jax.skills.gan import GanConfig, make_gan

DiscriminatorConfig = DrailConfig | GanConfig


def make_discriminator(cfg: DiscriminatorConfig, input_size: int) -> Discriminator:
    """The discriminator described by ``cfg`` over transition features (B, input_size)."""
    if isinstance(cfg, DrailConfig):
        return make_drail(cfg, input_size)
    if isinstance(cfg, GanConfig):
        return make_gan(cfg, input_size)
    raise DiscriminatorConfigError(f"expected a DrailConfig or GanConfig, got {type(cfg)}")
