"""The one interface every conditioning encoder implements.

An encoder turns a feature sequence of one clip, ``(T, F)`` at the control rate, into one latent
per control step, ``(T, latent_dim)``. The student only sees latents, so a motion autoencoder
(now) and text, audio or FLD encoders (later) are interchangeable behind this protocol.
Encoders are frozen dataclasses holding static settings; their weights (and any feature
statistics they need) live in the ``params`` pytree, so ``encode`` is a pure, jittable function.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

Params = Any  # a pytree of arrays


@runtime_checkable
class Encoder(Protocol):
    """``init(key) -> params`` and ``encode(params, x (T, F)) -> (T, latent_dim)``."""

    @property
    def name(self) -> str:
        """Short identifier, used in checkpoint configs and logs."""
        ...

    @property
    def latent_dim(self) -> int:
        """Width of each latent."""
        ...

    def init(self, key: jax.Array) -> Params:
        """Fresh parameters."""
        ...

    def encode(self, params: Params, x: jax.Array) -> jax.Array:
        """Latents of one clip: ``x (T, F) -> (T, latent_dim)``, one per control step."""
        ...
