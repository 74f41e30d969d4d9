"""The exported policy: ONE self-describing ``.npz`` (``np.savez``, no pickle).

Entries:

* ``meta``: a JSON string (format, version, network config, actor ObsSpec, robot facts, timing,
  provenance and the name/shape of every array below);
* ``params/actor/...``: actor parameters, flax tree keys joined by ``/`` (no critic);
* ``obs/mean``, ``obs/std``: (A_obs,) observation normaliser (0 / 1 when the run had none);
* ``robot/default_joint_pos``, ``robot/kp``, ``robot/kd``, ``robot/action_scale``: (J,).

A controller needs nothing else: ``ctrl = default_joint_pos + action_scale · clip(π(obs), ±c)``
every ``control_dt`` with the observation laid out as ``actor_spec`` says. ``load_policy_file``
and ``PolicyFile.policy()`` need only NumPy (JAX is imported lazily by the export side only).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.export.numpy_policy import NumpyPolicy

FORMAT = "ghost_jax.policy"
VERSION = 1
ROBOT_ARRAYS = ("default_joint_pos", "kp", "kd", "action_scale")
META_KEYS = ("format", "version", "network", "actor_spec", "obs_size", "action_size", "robot",
             "model_hash", "joint_names", "action_clip", "control_dt", "physics_dt",
             "tracked_bodies", "future_steps", "env_config", "arrays")


class PolicyFileError(ValueError):
    """A policy file cannot be used; the message names the file and the problem."""


@dataclasses.dataclass(frozen=True, eq=False)
class PolicyFile:
    """Everything an exported policy holds (see module docstring). J joints, A_obs obs size.

    Attributes:
      network: ``config_to_dict(NetworkConfig)`` of the actor-critic.
      params: flat actor parameters, ``"actor/hidden_0/kernel"`` -> array.
      obs_mean, obs_std: (A_obs,).
      actor_spec: ``ObsSpec.to_dict()`` of the actor observation.
      robot, model_hash: robot name and ``RobotSpec.model_hash`` of the MJCF trained on.
      joint_names: (J,) actuator/joint order of actions and joint observations.
      default_joint_pos, kp, kd, action_scale: (J,) q0, PD gains, s in ``q* = q0 + s·a``.
      action_clip: actions are clipped to ±action_clip.
      control_dt, physics_dt: policy period and MuJoCo timestep, s.
      tracked_bodies, future_steps: reference bodies and the future frames the actor sees.
      env_config: ``dataclasses.asdict(TrackingConfig)`` of the training env.
      source: provenance (run directory, iteration, env steps, clips, export time).
    """

    network: dict[str, Any]
    params: dict[str, np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    actor_spec: dict[str, Any]
    robot: str
    model_hash: str
    joint_names: tuple[str, ...]
    default_joint_pos: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    action_scale: np.ndarray
    action_clip: float
    control_dt: float
    physics_dt: float
    tracked_bodies: tuple[str, ...]
    future_steps: tuple[int, ...]
    env_config: dict[str, Any]
    source: dict[str, Any] = dataclasses.field(default_factory=dict)
    version: int = VERSION
    path: Path | None = None

    @property
    def obs_size(self) -> int:
        return int(self.obs_mean.shape[0])

    @property
    def action_size(self) -> int:
        return len(self.joint_names)

    @property
    def substeps(self) -> int:
        return round(self.control_dt / self.physics_dt)

    def policy(self, dtype: type = np.float32) -> NumpyPolicy:
        """The NumPy actor: raw obs (..., A_obs) -> action mean (..., J)."""
        return NumpyPolicy(self.network, self.params, self.obs_mean, self.obs_std, dtype)

    def obs_spec(self):
        """The actor ``ObsSpec`` (imports the env package, hence JAX)."""
        from ghost_jax.envs.obs_spec import ObsSpec

        return ObsSpec.from_dict(self.actor_spec)

    def tracking_config(self):
        """The training env's ``TrackingConfig`` (imports JAX); ``PolicyFileError`` for
        settings this version of the env does not know (a file from another version)."""
        from ghost_jax.envs.config import TrackingConfig

        cfg = dict(self.env_config)
        unknown = sorted(set(cfg) - {f.name for f in dataclasses.fields(TrackingConfig)})
        if unknown:
            raise PolicyFileError(f"{self.path or 'policy'}: env settings {', '.join(unknown)} "
                                  "are unknown to this version of ghost_jax")
        cfg["future_steps"] = tuple(cfg["future_steps"])
        try:
            return TrackingConfig(**cfg)
        except ValueError as err:
            raise PolicyFileError(f"{self.path or 'policy'}: env settings: {err}") from err


def _arrays(pf: PolicyFile) -> dict[str, np.ndarray]:
    out = {f"params/{k}": np.asarray(v) for k, v in pf.params.items()}
    out["obs/mean"] = np.asarray(pf.obs_mean, np.float32)
    out["obs/std"] = np.asarray(pf.obs_std, np.float32)
    for name in ROBOT_ARRAYS:
        out[f"robot/{name}"] = np.asarray(getattr(pf, name), np.float64)
    return out


def policy_file_contents(pf: PolicyFile) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(meta, arrays)`` of the file ``save_policy_file`` writes (``meta["arrays"]`` lists
    the shapes of ``arrays``; a caller that adds arrays adds their shapes there too)."""
    arrays = _arrays(pf)
    meta = {
        "format": FORMAT, "version": VERSION, "network": pf.network, "actor_spec": pf.actor_spec,
        "obs_size": pf.obs_size, "action_size": pf.action_size, "robot": pf.robot,
        "model_hash": pf.model_hash, "joint_names": list(pf.joint_names),
        "action_clip": float(pf.action_clip), "control_dt": float(pf.control_dt),
        "physics_dt": float(pf.physics_dt), "tracked_bodies": list(pf.tracked_bodies),
        "future_steps": [int(s) for s in pf.future_steps], "env_config": pf.env_config,
        "source": pf.source, "arrays": {k: list(v.shape) for k, v in arrays.items()},
    }
    return meta, arrays


def write_policy_npz(path: str | os.PathLike, meta: dict[str, Any],
                     arrays: dict[str, np.ndarray]) -> Path:
    """Write ``meta`` (JSON) and ``arrays`` to ``path`` atomically (a temporary file, a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as f:  # a file object: np.savez would otherwise append ".npz"
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    tmp.replace(path)
    return path


def save_policy_file(pf: PolicyFile, path: str | os.PathLike) -> Path:
    """Write ``pf`` to ``path`` (atomically)."""
    return write_policy_npz(path, *policy_file_contents(pf))


def read_policy_npz(path: str | os.PathLike, fmt: str = FORMAT
                    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(meta, arrays)`` of a policy ``.npz`` of format ``fmt``, with every generic check
    (readable, format and version, ``META_KEYS``, array shapes and finiteness, robot arrays,
    the actor spec's size); ``PolicyFileError`` otherwise."""
    path = Path(path)

    def fail(problem: str) -> PolicyFileError:
        return PolicyFileError(f"{path}: {problem}")

    if not path.is_file():
        raise fail("no such policy file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zlib.error, ValueError, OSError, EOFError) as err:
        raise fail(f"not a readable policy .npz (truncated or corrupt?): {err}") from err
    if "meta" not in arrays:
        raise fail("no 'meta' entry: not a ghost_jax policy file")
    try:
        meta = json.loads(str(arrays.pop("meta")[()]))
    except (json.JSONDecodeError, TypeError, IndexError) as err:
        raise fail(f"'meta' is not valid JSON: {err}") from err
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise fail(f"format {meta.get('format') if isinstance(meta, dict) else None!r}, "
                   f"expected {fmt!r}")
    if meta.get("version") != VERSION:
        raise fail(f"format version {meta.get('version')!r}; this ghost_jax reads version "
                   f"{VERSION} (re-export the policy)")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise fail(f"metadata lacks {missing}")
    expected: Mapping[str, list[int]] = meta["arrays"]
    absent = [k for k in expected if k not in arrays]
    required = ["obs/mean", "obs/std", *(f"robot/{n}" for n in ROBOT_ARRAYS)]
    absent += [k for k in required if k not in expected]
    if absent:
        raise fail(f"missing arrays {absent}")
    for key, shape in expected.items():
        if list(arrays[key].shape) != list(shape):
            raise fail(f"array {key!r} has shape {arrays[key].shape}, metadata says {shape}")
        if not np.issubdtype(arrays[key].dtype, np.floating):
            raise fail(f"array {key!r} has dtype {arrays[key].dtype}, expected floats")
        if not np.all(np.isfinite(arrays[key])):
            raise fail(f"array {key!r} holds NaN or inf (re-export from a good checkpoint)")
    num_joints, obs_size = len(meta["joint_names"]), int(meta["obs_size"])
    for name in ROBOT_ARRAYS:
        if arrays[f"robot/{name}"].shape != (num_joints,):
            raise fail(f"robot/{name} must have {num_joints} entries (one per joint)")
    spec_size = sum(int(s) for _, s in meta["actor_spec"]["terms"])
    if spec_size != obs_size or arrays["obs/mean"].shape != (obs_size,):
        raise fail(f"obs size {obs_size}, actor spec {spec_size}, normaliser "
                   f"{arrays['obs/mean'].shape}")
    return meta, arrays


def policy_fields(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray], path: Path
                  ) -> dict[str, Any]:
    """``PolicyFile``'s fields from a checked ``read_policy_npz`` result."""
    return dict(
        network=meta["network"],
        params={k[len("params/"):]: v for k, v in arrays.items() if k.startswith("params/")},
        obs_mean=arrays["obs/mean"], obs_std=arrays["obs/std"], actor_spec=meta["actor_spec"],
        robot=str(meta["robot"]), model_hash=str(meta["model_hash"]),
        joint_names=tuple(meta["joint_names"]),
        **{n: arrays[f"robot/{n}"] for n in ROBOT_ARRAYS},
        action_clip=float(meta["action_clip"]), control_dt=float(meta["control_dt"]),
        physics_dt=float(meta["physics_dt"]), tracked_bodies=tuple(meta["tracked_bodies"]),
        future_steps=tuple(int(s) for s in meta["future_steps"]),
        env_config=meta["env_config"], source=meta.get("source", {}), version=VERSION, path=path,
    )


def load_policy_file(path: str | os.PathLike) -> PolicyFile:
    """Read and validate a policy file.

    Raises:
      PolicyFileError: the file is missing, unreadable (truncated/corrupt), of another format
        or version, lacks entries, or its arrays disagree with its metadata or are not finite.
    """
    path = Path(path)

    def fail(problem: str) -> PolicyFileError:
        return PolicyFileError(f"{path}: {problem}")

    meta, arrays = read_policy_npz(path)
    pf = PolicyFile(**policy_fields(meta, arrays, path))
    num_joints, obs_size = pf.action_size, pf.obs_size
    try:
        out = pf.policy()(np.zeros(obs_size, np.float32))
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise fail(f"the stored parameters do not form the stored network: {err!r}") from err
    if out.shape != (num_joints,):
        raise fail(f"the network outputs {out.shape} actions for {num_joints} joints")
    return pf


def flatten_params(tree: Mapping[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    """Nested dict of arrays -> ``{"a/b/c": np.ndarray}`` (float32)."""
    out: dict[str, np.ndarray] = {}
    for key, value in tree.items():
        name = f"{prefix}/{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten_params(value, name))
        else:
            out[name] = np.asarray(value, np.float32)
    return out


def build_policy_file(network_config, params: Mapping[str, Any], spec, env_cfg, actor_spec,
                      obs_mean: np.ndarray | None = None, obs_std: np.ndarray | None = None,
                      source: Mapping[str, Any] | None = None) -> PolicyFile:
    """A ``PolicyFile`` from a network config and params ``{"actor": ..., ...}``.

    Args:
      network_config: the (resolved) ``NetworkConfig``.
      params: actor-critic params; only ``params["actor"]`` is kept.
      spec: the ``RobotSpec`` trained on; env_cfg: its ``TrackingConfig``.
      actor_spec: the env's actor ``ObsSpec``.
      obs_mean, obs_std: (A_obs,) normaliser, or None for an identity normaliser.
    """
    from ghost_jax.nets.actor_critic import config_to_dict, json_ready

    size = actor_spec.size
    mean = np.zeros(size, np.float32) if obs_mean is None else np.asarray(obs_mean, np.float32)
    std = np.ones(size, np.float32) if obs_std is None else np.asarray(obs_std, np.float32)
    src = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(source or {})}
    return PolicyFile(
        network=config_to_dict(network_config),
        params=flatten_params({"actor": params["actor"]}),
        obs_mean=mean, obs_std=std, actor_spec=actor_spec.to_dict(), robot=spec.name,
        model_hash=spec.model_hash, joint_names=tuple(spec.joint_names),
        default_joint_pos=np.asarray(spec.default_joint_pos), kp=np.asarray(spec.kp),
        kd=np.asarray(spec.kd), action_scale=np.asarray(spec.action_scale),
        action_clip=float(env_cfg.action_clip), control_dt=float(env_cfg.control_dt),
        physics_dt=float(spec.mj_model().opt.timestep),
        tracked_bodies=tuple(spec.tracked_bodies), future_steps=tuple(env_cfg.future_steps),
        env_config=json_ready(dataclasses.asdict(env_cfg)), source=json_ready(src),
    )


def export_policy(run_dir: str | os.PathLike, out_path: str | os.PathLike) -> PolicyFile:
    """Export the newest checkpoint of ``run_dir`` to ``out_path``; returns the written file."""
    pf = policy_file_from_run(run_dir)
    save_policy_file(pf, out_path)
    return dataclasses.replace(pf, path=Path(out_path))


def restore_actor(run_dir: Path, network: Any, obs_size: int,
                  log: Callable[[str], None] = print) -> tuple[int, dict]:
    """``(step, {"ppo": {"params": {"actor": ...}}, "actor_norm": {"mean", "std"} (O,),
    "iteration"})`` of the newest checkpoint of ``run_dir`` whose actor parameters are finite:
    an orbax partial restore against ``network``'s shapes (``jax.eval_shape``), so nothing is
    compiled and checkpoints with extra train-state fields still load.

    Raises:
      FileNotFoundError: no usable checkpoint.
    """
    import jax

    from ghost_jax.runs import restore_newest_step

    shapes = jax.eval_shape(network.init, jax.random.PRNGKey(0))
    vec = jax.ShapeDtypeStruct((obs_size,), np.float32)
    item = {"ppo": {"params": {"actor": shapes["actor"]}},
            "actor_norm": {"mean": vec, "std": vec},
            "iteration": jax.ShapeDtypeStruct((), np.int32)}
    found = restore_newest_step(
        Path(run_dir) / "checkpoints", item, partial=True, numpy=True, log=log,
        valid=lambda t: all(np.all(np.isfinite(x)) for x in jax.tree.leaves(t["ppo"]["params"])))
    if found is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint to export")
    return found


def policy_file_from_run(run_dir: str | os.PathLike, log: Callable[[str], None] = print
                         ) -> PolicyFile:
    """The ``PolicyFile`` of the newest usable checkpoint of teacher run ``run_dir`` (not
    written; unreadable or non-finite checkpoints are skipped with a note, ``log``).

    Only the actor parameters, the actor normaliser and the iteration are read back (an orbax
    partial restore against shapes from ``jax.eval_shape``), so nothing is compiled, no motion
    is loaded and checkpoints with extra or older train-state fields still export.
    """

    from ghost_jax.envs import observations as O
    from ghost_jax.nets.actor_critic import make_actor_critic
    from ghost_jax.robots import load_robot
    from ghost_jax.teacher import loop

    run_dir = Path(run_dir)
    if not (run_dir / "config.json").is_file():
        raise FileNotFoundError(f"{run_dir}: no config.json (not a run directory)")
    cfg = loop.run_config_from_dict(json.loads((run_dir / "config.json").read_text()))
    spec = load_robot(cfg.robot)
    actor_spec = O.actor_spec(cfg.env, spec.num_joints)
    critic_spec = O.critic_spec(cfg.env, spec.num_joints, len(spec.tracked_bodies),
                                spec.mj_model().nbody)
    network = make_actor_critic(cfg.teacher.network, actor_spec.size, critic_spec.size,
                                spec.num_joints)
    step, saved = restore_actor(run_dir, network, actor_spec.size, log)
    norm = cfg.teacher.normalize_obs
    iteration = int(saved["iteration"])
    return build_policy_file(
        cfg.teacher.network, saved["ppo"]["params"], spec, cfg.env, actor_spec,
        obs_mean=saved["actor_norm"]["mean"] if norm else None,
        obs_std=saved["actor_norm"]["std"] if norm else None,
        source={"run_dir": str(run_dir.resolve()), "checkpoint": int(step),
                "iteration": iteration,
                "env_steps": iteration * cfg.teacher.steps_per_iteration,
                "motions": list(cfg.motions) or ["builtin"], "motion_fps": cfg.motion_fps},
    )


__all__ = ["FORMAT", "VERSION", "PolicyFile", "PolicyFileError", "build_policy_file",
           "export_policy", "flatten_params", "load_policy_file", "policy_fields",
           "policy_file_contents", "policy_file_from_run", "read_policy_npz", "save_policy_file",
           "write_policy_npz"]
