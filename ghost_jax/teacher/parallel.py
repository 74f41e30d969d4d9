"""Data-parallel training over local devices with ``jax.sharding``.

Environments (the leading axis of every ``env_state`` leaf) are split over a 1-D mesh axis
``"data"``; parameters, optimiser and normaliser states are replicated. The compiled update is
then one SPMD program: rollouts run where their envs live, and the global-batch loss (a mean
over all envs' samples) makes XLA average the gradients across devices, so N devices compute
the same update as one device with the same global batch. The env's arrays (model, motion
library) are replicated too (``replicate``). Under ``jax.distributed`` (several processes,
``ghost_jax.distributed``) the mesh takes ``num_devices`` local devices of every process and
each process places only its own shards of the (identical) full state.
"""

from __future__ import annotations

from typing import TypeVar

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ghost_jax import distributed
from ghost_jax.teacher.train import TrainState

DATA_AXIS = "data"
T = TypeVar("T")


def make_mesh(num_devices: int) -> Mesh:
    """A 1-D mesh over the first ``num_devices`` devices (of every process, when several)."""
    if distributed.multi_process():
        return distributed.global_mesh(num_devices, DATA_AXIS)
    available = jax.devices()
    if num_devices > len(available):
        raise ValueError(f"--devices {num_devices}: only {len(available)} device(s) visible")
    return Mesh(available[:num_devices], (DATA_AXIS,))


def replicate(tree: T, mesh: Mesh) -> T:
    """Every array leaf of ``tree`` (e.g. the env: model, motion library) copied to every
    device of ``mesh``, so a jitted update sees one device set for all its arguments."""
    return distributed.put(tree, NamedSharding(mesh, PartitionSpec()))


def shard_train_state(state: TrainState, mesh: Mesh) -> TrainState:
    """Place ``state`` on ``mesh``: envs split along ``"data"``, everything else replicated."""
    num_envs = jax.tree.leaves(state.env_state)[0].shape[0]
    if num_envs % mesh.size:
        raise ValueError(f"num_envs {num_envs} must be a multiple of the {mesh.size} devices")
    replicated = NamedSharding(mesh, PartitionSpec())
    split = NamedSharding(mesh, PartitionSpec(DATA_AXIS))
    shardings = jax.tree.map(lambda _: replicated, state)
    shardings = shardings.replace(env_state=jax.tree.map(lambda _: split, state.env_state))
    return distributed.put(state, shardings)
