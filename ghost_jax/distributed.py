"""Multi-process (multi-host) training through JAX's multi-controller runtime.

Every process runs the same program. ``initialize`` joins the processes through
``jax.distributed.initialize`` (a coordination service on process 0 at ``coordinator``);
``jax.devices()`` then lists every process's devices and one global ``jax.sharding.Mesh``
spans them (``global_mesh``): envs are split over all devices of all processes, parameters
replicated, and the compiled update is one SPMD program whose gradient all-reduce crosses
processes (NCCL on GPUs, gloo on CPUs). Each process builds the full initial state from the
same key and keeps only its own shards (``put``, through ``jax.make_array_from_callback``).

Where the settings come from (``DistributedConfig.resolve``): flags first, then
``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID`` (read here), then what ``jax.distributed.initialize``
reads or detects itself and is passed through untouched: ``JAX_COORDINATOR_ADDRESS``,
``JAX_LOCAL_DEVICE_IDS`` and cluster environments (SLURM: ``SLURM_JOB_ID``, ``SLURM_NTASKS``,
``SLURM_PROCID``, ... ; Open MPI; Kubernetes).

Failure behaviour: a process that never joins makes the others fail in ``initialize`` after
``init_timeout_s``; a process that dies mid-run is noticed by the coordination service when
its heartbeats stop, and the others are ended by JAX (non-zero exit, usually SIGABRT) within
``heartbeat_timeout_s`` plus a few seconds (often sooner: a collective that loses its peer
fails at once, and a dead coordinator is noticed at once). Checkpoints are written only when
every process reached the save (orbax coordinates), so the newest finished one stays intact.

Only process 0 (``is_primary``) writes the run's config, logs, TensorBoard and metrics.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping
from typing import Any, TypeVar

import jax
import numpy as np
from jax.sharding import Mesh

T = TypeVar("T")
_ADDRESS = re.compile(r"^\[?[\w.:-]+\]?:\d{1,5}$")


class DistributedConfigError(ValueError):
    """Multi-process settings that cannot form a run."""


@dataclasses.dataclass(frozen=True)
class DistributedConfig:
    """How this process joins a multi-process run (None: ``jax.distributed`` detects it).

    Attributes:
      coordinator: ``HOST:PORT`` of process 0's coordination service (env
        ``JAX_COORDINATOR_ADDRESS``, or the cluster's: SLURM's first node).
      num_processes: processes in the run (env ``JAX_NUM_PROCESSES``, or SLURM_NTASKS).
      process_id: this process's rank, 0 .. num_processes - 1 (env ``JAX_PROCESS_ID``, or
        SLURM_PROCID); process 0 hosts the coordinator and writes the logs.
      local_device_ids: this process's accelerators (env ``JAX_LOCAL_DEVICE_IDS``; default
        all visible ones, or the cluster's split).
      cpu_devices: host (CPU) devices per process (``jax_num_cpu_devices``; tests on CPU).
      init_timeout_s: seconds ``initialize`` waits for every process to join.
      heartbeat_timeout_s: seconds without a process's heartbeat after which the others are
        ended with an error.
      enabled: join a run even with nothing above set (a cluster environment says all).
    """

    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None
    local_device_ids: tuple[int, ...] | None = None
    cpu_devices: int | None = None
    init_timeout_s: int = 300
    heartbeat_timeout_s: int = 100
    enabled: bool = False

    @property
    def active(self) -> bool:
        """This process is one of several (``initialize`` has work to do)."""
        return self.enabled or self.coordinator is not None or (self.num_processes or 1) > 1

    def resolve(self, environ: Mapping[str, str] = os.environ) -> DistributedConfig:
        """Fill ``num_processes`` / ``process_id`` from ``JAX_NUM_PROCESSES`` /
        ``JAX_PROCESS_ID`` where unset (``JAX_COORDINATOR_ADDRESS`` set: ``enabled``; JAX reads
        its value), then check the settings (``DistributedConfigError``)."""
        def from_env(name: str) -> int | None:
            text = environ.get(name)
            if text is None:
                return None
            try:
                return int(text)
            except ValueError:
                raise DistributedConfigError(f"{name}={text!r}: not an integer") from None

        cfg = dataclasses.replace(
            self, enabled=self.enabled or "JAX_COORDINATOR_ADDRESS" in environ,
            num_processes=self.num_processes if self.num_processes is not None
            else from_env("JAX_NUM_PROCESSES"),
            process_id=self.process_id if self.process_id is not None
            else from_env("JAX_PROCESS_ID"))
        cfg.check()
        return cfg

    def check(self) -> None:
        bad = []
        if self.coordinator is not None and not _ADDRESS.match(self.coordinator):
            bad.append(f"--coordinator {self.coordinator!r} is not HOST:PORT")
        if self.num_processes is not None and self.num_processes < 1:
            bad.append(f"--num-processes {self.num_processes} must be >= 1")
        if self.process_id is not None and (self.process_id < 0 or (
                self.num_processes is not None and self.process_id >= self.num_processes)):
            bad.append(f"--process-id {self.process_id} must be in 0 .. num_processes - 1 "
                       f"({self.num_processes})")
        if self.cpu_devices is not None and self.cpu_devices < 1:
            bad.append(f"cpu_devices {self.cpu_devices} must be >= 1")
        if self.init_timeout_s < 1 or self.heartbeat_timeout_s < 1:
            bad.append("timeouts must be >= 1 s")
        if bad:
            raise DistributedConfigError("; ".join(bad))


def initialize(cfg: DistributedConfig) -> None:
    """Join the multi-process run ``cfg`` describes, before anything else touches a device.

    CPU collectives go through gloo (``jax_cpu_collectives_implementation``), so CPU-only
    processes can train together; GPUs use NCCL regardless. Raises ``RuntimeError`` when this
    process joined already, or (JAX's) when its backends are already up. When the processes
    do not all join within ``cfg.init_timeout_s``, JAX ends this process (SIGABRT, exit 134)
    with ``DEADLINE_EXCEEDED`` in its log.
    """
    cfg = cfg.resolve()
    if jax.distributed.is_initialized():
        raise RuntimeError("jax.distributed is already initialized in this process")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    if cfg.cpu_devices is not None:
        jax.config.update("jax_num_cpu_devices", cfg.cpu_devices)
    jax.distributed.initialize(
        coordinator_address=cfg.coordinator, num_processes=cfg.num_processes,
        process_id=cfg.process_id,
        local_device_ids=list(cfg.local_device_ids) if cfg.local_device_ids else None,
        initialization_timeout=cfg.init_timeout_s,
        heartbeat_timeout_seconds=cfg.heartbeat_timeout_s)


def is_primary() -> bool:
    """This is process 0 (the only one in a one-process run): it writes logs and configs."""
    return jax.process_index() == 0


def multi_process() -> bool:
    """More than one process takes part in this run."""
    return jax.process_count() > 1


def global_mesh(per_process: int, axis: str) -> Mesh:
    """A 1-D mesh over the first ``per_process`` local devices of every process, in process
    order (process 0's devices first), so mesh position ``i`` holds the ``i``-th env shard."""
    by_process: dict[int, list[jax.Device]] = {}
    for d in sorted(jax.devices(), key=lambda d: (d.process_index, d.id)):
        by_process.setdefault(d.process_index, []).append(d)
    short = {p: len(ds) for p, ds in by_process.items() if len(ds) < per_process}
    if short:
        raise DistributedConfigError(f"--devices {per_process} per process: processes "
                                     f"{sorted(short)} have only {min(short.values())}")
    devices = [d for p in sorted(by_process) for d in by_process[p][:per_process]]
    return Mesh(np.array(devices), (axis,))


def put(tree: T, shardings: Any) -> T:
    """``tree`` (the same values in every process, e.g. an init from the same key) placed as
    global arrays with ``shardings`` (one per leaf, or one for all): each process keeps the
    shards of its own devices. One process: ``jax.device_put``."""
    if not multi_process():
        return jax.device_put(tree, shardings)
    leaves, treedef = jax.tree.flatten(tree)
    if not isinstance(shardings, jax.sharding.Sharding):
        shardings = treedef.flatten_up_to(shardings)
    else:
        shardings = [shardings] * len(leaves)

    def one(x: Any, sharding: jax.sharding.Sharding) -> jax.Array:
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])

    return jax.tree.unflatten(treedef, [one(x, s) for x, s in zip(leaves, shardings,
                                                                  strict=True)])


def host_local(tree: T) -> T:
    """Every array leaf of ``tree`` as NumPy values this process can read: a replicated one
    from its local copy, one split over several processes gathered
    (``multihost_utils.process_allgather``: a collective, so every process calls this with the
    same tree). One process: ``tree`` itself."""
    if not multi_process():
        return tree
    from jax.experimental import multihost_utils

    def one(x: Any) -> Any:
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return x
        if x.is_fully_replicated:
            return np.asarray(x.addressable_data(0))
        return multihost_utils.process_allgather(x, tiled=True)

    return jax.tree.map(one, tree)


def any_process(flag: bool) -> bool:
    """``flag`` is true in some process (a collective every process calls), so that decisions
    such as "the wall-clock budget is spent" are the same everywhere; one process: ``flag``."""
    if not multi_process():
        return flag
    from jax.experimental import multihost_utils

    return bool(np.any(multihost_utils.process_allgather(np.array([flag]), tiled=True)))
