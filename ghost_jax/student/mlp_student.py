"""The regression baseline: the diffusion student's inputs mapped straight to an action."""

from __future__ import annotations

import flax.linen as nn
import jax

from ghost_jax.nets.mlp import MLP
from ghost_jax.student.denoiser import LatentMLP, student_condition


class MLPStudent(nn.Module):
    """concat(LatentMLP(latent), proprio) -> ELU MLP -> action; trained with ``mlp_student_loss``.

    Attributes:
      action_dim: A.
      hidden: hidden widths of the action MLP.
      latent_hidden, latent_out: ``LatentMLP`` widths (64 -> 128 -> 64 by default).
    """

    action_dim: int
    hidden: tuple[int, ...] = (512, 256, 128)
    latent_hidden: int = 128
    latent_out: int = 64

    @nn.compact
    def __call__(self, latent: jax.Array, proprio: jax.Array) -> jax.Array:
        """latent (..., L), proprio history (..., P) -> action (..., A)."""
        embed = LatentMLP(self.latent_hidden, self.latent_out, name="latent_mlp")(latent)
        return MLP(self.hidden, out_size=self.action_dim, activation="elu",
                   init_scheme="lecun", name="mlp")(student_condition(embed, proprio))
