"""A fixed-capacity ring buffer of agent samples for the discriminator (ASE / AMP replay).

ASE mixes old agent samples into the discriminator's agent half so that it does not forget the
policy's past mistakes. Insertion follows ASE's ``_store_replay_amp_obs``: while the buffer
has not yet been filled once every new sample is stored; after that each is kept with
probability ``keep_prob`` (0.01 in ASE, capacity 200 000). Kept samples are written at the
ring pointer in batch order; the oldest entries are overwritten.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


class ReplayError(ValueError):
    """A replay buffer was built or used with inconsistent sizes."""


@struct.dataclass
class ReplayBuffer:
    """Ring buffer state (a pytree; capacity C and width X are static shapes)."""

    data: jax.Array  # (C, X) stored samples (zeros where never written)
    pointer: jax.Array  # () int32, next slot to write
    count: jax.Array  # () int32, samples written so far (not capped at C)

    @property
    def capacity(self) -> int:
        """C (static)."""
        return self.data.shape[0]


def init_replay(capacity: int, width: int) -> ReplayBuffer:
    """An empty buffer for ``capacity`` samples of ``width`` features."""
    if capacity < 1 or width < 1:
        raise ReplayError(f"replay buffer needs capacity >= 1 and width >= 1, got "
                          f"{capacity} and {width}")
    return ReplayBuffer(jnp.zeros((capacity, width), jnp.float32), jnp.zeros((), jnp.int32),
                        jnp.zeros((), jnp.int32))


def replay_insert(buffer: ReplayBuffer, samples: jax.Array, key: jax.Array,
                  keep_prob: float | jax.Array = 0.01) -> ReplayBuffer:
    """Store ``samples (N, X)`` (N ≤ C): all of them until the buffer is full, then each with
    probability ``keep_prob``."""
    n, width = samples.shape
    if n > buffer.capacity or width != buffer.data.shape[1]:
        raise ReplayError(f"replay insert of {samples.shape} into a buffer of "
                          f"{buffer.data.shape}: need N <= capacity and the same width")
    p = jnp.where(buffer.count >= buffer.capacity, keep_prob, 1.0)
    keep = jax.random.bernoulli(key, p, (n,))
    offset = jnp.cumsum(keep) - 1
    slot = jnp.where(keep, (buffer.pointer + offset) % buffer.capacity, buffer.capacity)
    data = buffer.data.at[slot].set(samples.astype(buffer.data.dtype), mode="drop")
    kept = jnp.sum(keep, dtype=jnp.int32)
    return ReplayBuffer(data, (buffer.pointer + kept) % buffer.capacity, buffer.count + kept)


def replay_sample(buffer: ReplayBuffer, key: jax.Array, num: int,
                  fallback: jax.Array) -> jax.Array:
    """``num`` samples (num, X) drawn uniformly (with replacement) from the filled part.

    Args:
      fallback: (num, X) returned instead while the buffer is still empty (ASE uses the
        current agent samples then).
    """
    if fallback.shape != (num, buffer.data.shape[1]):
        raise ReplayError(f"replay fallback must be ({num}, {buffer.data.shape[1]}), got "
                          f"{fallback.shape}")
    filled = jnp.minimum(buffer.count, buffer.capacity)
    index = jax.random.randint(key, (num,), 0, jnp.maximum(filled, 1))
    return jnp.where(filled > 0, buffer.data[index], fallback)
