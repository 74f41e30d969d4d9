"""Exported LaCoLoco policies: a skill policy, or a high-level controller with its skill policy.

One self-describing ``.npz`` of format ``ghost_jax.skill_policy`` (``load_policy_file`` refuses
it: a skill policy needs a latent and is no tracking policy). The layout is the policy file's
(``policy_file``): ``meta`` JSON with the robot facts, timing, env config and actor spec,
``params/actor/...`` (the skill actor: ``style/...`` and ``trunk/...``), ``obs/mean``,
``obs/std`` (O,) and ``robot/...`` (J,), plus

* in ``meta``: ``"kind"`` (``"skills"`` or ``"hlc"``), ``"skills"``: ``{"latent_size": d,
  "skill_env": SkillEnvConfig fields, "hand_site": [id, name]}``, and for an HLC ``"hlc"``:
  ``{"network": NetworkConfig fields, "actor_spec": ObsSpec, "config": HlcConfig fields}``;
* ``hlc/params/actor/...``, ``hlc/obs/mean``, ``hlc/obs/std`` (O + 3,): the HLC's MLP actor.

A controller for a skill: every ``control_dt`` act on ``π(obs (O,), z (d,))`` (``z`` on the
unit sphere; the observation laid out as ``actor_spec``, the skill env's proprioception) as a
tracking policy's action. For an HLC: every ``llc_steps`` control steps ``a = π_H(concat(obs,
command (3,)))`` (``skills.hlc.task_obs``) and ``z = a / ‖a‖``. Loading and inference need only
NumPy (``NumpySkillPolicy``; the HLC actor is a ``NumpyPolicy``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ghost_jax.export.numpy_policy import ACTIVATIONS, NumpyPolicy, mlp, unflatten
from ghost_jax.export.policy_file import (
    PolicyFile,
    PolicyFileError,
    flatten_params,
    policy_fields,
    policy_file_contents,
    read_policy_npz,
    restore_actor,
    write_policy_npz,
)

FORMAT = "ghost_jax.skill_policy"
KINDS = ("skills", "hlc")
SKILL_NETWORK_KEYS = ("latent_size", "style_hidden", "style_activation", "actor_hidden",
                      "activation")


class NumpySkillPolicy:
    """The skill actor in NumPy: ``(obs (..., O) raw, z (..., d)) -> action mean (..., J)``.

    ``skills.policy.StyleActor``: ``μ = trunk(concat((obs − mean)/std, tanh(style(z))))``.
    """

    def __init__(self, network: Mapping[str, Any], params: Mapping[str, np.ndarray],
                 obs_mean: np.ndarray, obs_std: np.ndarray, dtype: type = np.float32) -> None:
        missing = [k for k in SKILL_NETWORK_KEYS if k not in network]
        if missing:
            raise ValueError(f"skill network config lacks {missing}")
        for name in (network["style_activation"], network["activation"]):
            if name not in ACTIVATIONS:
                raise ValueError(f"unknown activation {name!r}; known: {sorted(ACTIVATIONS)}")
        self.latent_size = int(network["latent_size"])
        self.style_act = ACTIVATIONS[network["style_activation"]]
        self.act = ACTIVATIONS[network["activation"]]
        self.num_style = len(network["style_hidden"])
        self.num_trunk = len(network["actor_hidden"])
        self.params = unflatten({k: np.asarray(v, dtype) for k, v in params.items()})
        self.dtype = dtype
        self.obs_mean = np.asarray(obs_mean, dtype)
        self.obs_std = np.asarray(obs_std, dtype)
        self.obs_size = int(self.obs_mean.shape[-1])

    def __call__(self, obs: np.ndarray, z: np.ndarray) -> np.ndarray:
        obs, z = np.asarray(obs, self.dtype), np.asarray(z, self.dtype)
        if obs.shape[-1] != self.obs_size or z.shape[-1] != self.latent_size:
            raise ValueError(f"skill policy expects obs (..., {self.obs_size}) and z (..., "
                             f"{self.latent_size}), got {obs.shape} and {z.shape}")
        x = (obs - self.obs_mean) / self.obs_std
        style = np.tanh(mlp(self.params["style"], z, self.num_style, self.style_act, False))
        style = np.broadcast_to(style, (*x.shape[:-1], self.latent_size))
        return mlp(self.params["trunk"], np.concatenate([x, style], axis=-1), self.num_trunk,
                   self.act, False)


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class SkillFile(PolicyFile):
    """A skill policy (``PolicyFile``'s fields: its network, actor and robot facts) and
    optionally the high-level controller that steers it.

    Attributes (besides ``PolicyFile``'s):
      skill_env: ``SkillEnvConfig`` fields; hand_site: (site id, name) the reach task reads.
      hlc: None, or ``{"network", "actor_spec", "config"}`` of the HLC.
      hlc_params: flat ``"actor/..."`` HLC parameters; hlc_obs_mean, hlc_obs_std (O + 3,).
    """

    skill_env: dict[str, Any]
    hand_site: tuple[int, str]
    hlc: dict[str, Any] | None = None
    hlc_params: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    hlc_obs_mean: np.ndarray | None = None
    hlc_obs_std: np.ndarray | None = None

    @property
    def kind(self) -> str:
        return "skills" if self.hlc is None else "hlc"

    @property
    def latent_size(self) -> int:
        return int(self.network["latent_size"])

    def policy(self, dtype: type = np.float32) -> NumpySkillPolicy:  # type: ignore[override]
        """The NumPy skill actor ``(obs, z) -> action mean``."""
        return NumpySkillPolicy(self.network, self.params, self.obs_mean, self.obs_std, dtype)

    def hlc_policy(self, dtype: type = np.float32) -> NumpyPolicy:
        """The NumPy HLC actor: raw ``concat(obs, command)`` -> a (d,) (z = a/‖a‖)."""
        if self.hlc is None:
            raise PolicyFileError(f"{self.path or 'skill policy'}: no high-level controller "
                                  "(a skill file; export an hlc run)")
        return NumpyPolicy(self.hlc["network"], self.hlc_params, self.hlc_obs_mean,
                           self.hlc_obs_std, dtype)

    def skill_env_config(self):
        """The ``SkillEnvConfig`` trained with (imports JAX)."""
        from ghost_jax.skills.env import SkillEnvConfig

        return SkillEnvConfig(**self.skill_env)

    def hlc_config(self):
        """The HLC's ``HlcConfig`` (imports JAX)."""
        from ghost_jax.skills.hlc import HlcConfig

        if self.hlc is None:
            raise PolicyFileError(f"{self.path or 'skill policy'}: no high-level controller")
        cfg = dict(self.hlc["config"])
        for box in ("full_box", "easy_box"):
            cfg[box] = tuple(tuple(float(v) for v in row) for row in cfg[box])
        return HlcConfig(**cfg)


def _normaliser(size: int, mean: Any, std: Any) -> tuple[np.ndarray, np.ndarray]:
    if mean is None:
        return np.zeros(size, np.float32), np.ones(size, np.float32)
    return np.asarray(mean, np.float32), np.asarray(std, np.float32)


def build_skill_file(network_config: Any, params: Mapping[str, Any], spec: Any, env_cfg: Any,
                     skill_env_cfg: Any, actor_spec: Any, hand_site: int,
                     obs_mean: Any = None, obs_std: Any = None,
                     source: Mapping[str, Any] | None = None) -> SkillFile:
    """A ``SkillFile`` of a skill actor.

    Args:
      network_config: the ``SkillNetworkConfig``; params: actor-critic params (only
        ``params["actor"]`` is kept).
      spec: the ``RobotSpec``; env_cfg: its ``TrackingConfig``; skill_env_cfg: the
        ``SkillEnvConfig``; actor_spec: the skill env's actor ``ObsSpec`` (O, without z).
      hand_site: the reach task's site id.
      obs_mean, obs_std: (O,) actor normaliser, None: the identity.
    """
    import mujoco

    from ghost_jax.nets.actor_critic import json_ready

    mean, std = _normaliser(actor_spec.size, obs_mean, obs_std)
    model = spec.mj_model()
    src = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(source or {})}
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, int(hand_site))
    return SkillFile(
        network=json_ready(dataclasses.asdict(network_config)),
        params=flatten_params({"actor": params["actor"]}),
        obs_mean=mean, obs_std=std, actor_spec=actor_spec.to_dict(), robot=spec.name,
        model_hash=spec.model_hash, joint_names=tuple(spec.joint_names),
        default_joint_pos=np.asarray(spec.default_joint_pos), kp=np.asarray(spec.kp),
        kd=np.asarray(spec.kd), action_scale=np.asarray(spec.action_scale),
        action_clip=float(env_cfg.action_clip), control_dt=float(env_cfg.control_dt),
        physics_dt=float(model.opt.timestep), tracked_bodies=tuple(spec.tracked_bodies),
        future_steps=tuple(env_cfg.future_steps),
        env_config=json_ready(dataclasses.asdict(env_cfg)), source=json_ready(src),
        skill_env=json_ready(dataclasses.asdict(skill_env_cfg)),
        hand_site=(int(hand_site), str(name)))


def with_hlc(sf: SkillFile, network_config: Any, params: Mapping[str, Any], actor_spec: Any,
             hlc_cfg: Any, obs_mean: Any = None, obs_std: Any = None,
             source: Mapping[str, Any] | None = None) -> SkillFile:
    """``sf`` with the high-level controller (``NetworkConfig``, params ``{"actor": ...}``,
    its actor ``ObsSpec`` (O + 3), ``HlcConfig`` and (O + 3,) normaliser)."""
    from ghost_jax.nets.actor_critic import config_to_dict, json_ready

    mean, std = _normaliser(actor_spec.size, obs_mean, obs_std)
    src = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(source or {}),
           "skills": sf.source}
    hlc = {"network": config_to_dict(network_config), "actor_spec": actor_spec.to_dict(),
           "config": json_ready(dataclasses.asdict(hlc_cfg))}
    return dataclasses.replace(sf, hlc=hlc, hlc_params=flatten_params({"actor": params["actor"]}),
                               hlc_obs_mean=mean, hlc_obs_std=std, source=json_ready(src))


def save_skill_file(sf: SkillFile, path: str | os.PathLike) -> Path:
    """Write ``sf`` (atomically)."""
    meta, arrays = policy_file_contents(sf)
    meta.update(format=FORMAT, kind=sf.kind, skills={
        "latent_size": sf.latent_size, "skill_env": sf.skill_env,
        "hand_site": [int(sf.hand_site[0]), sf.hand_site[1]]})
    if sf.hlc is not None:
        meta["hlc"] = sf.hlc
        arrays.update({f"hlc/params/{k}": np.asarray(v, np.float32)
                       for k, v in sf.hlc_params.items()})
        arrays["hlc/obs/mean"] = np.asarray(sf.hlc_obs_mean, np.float32)
        arrays["hlc/obs/std"] = np.asarray(sf.hlc_obs_std, np.float32)
    meta["arrays"] = {k: list(v.shape) for k, v in arrays.items()}
    return write_policy_npz(path, meta, arrays)


def load_skill_file(path: str | os.PathLike) -> SkillFile:
    """Read and validate a skill (or HLC) policy file.

    Raises:
      PolicyFileError: as ``load_policy_file`` (another format included), a missing or
        incomplete skills / hlc section, or parameters that do not form the stored networks.
    """
    path = Path(path)

    def fail(problem: str) -> PolicyFileError:
        return PolicyFileError(f"{path}: {problem}")

    meta, arrays = read_policy_npz(path, FORMAT)
    kind, section = meta.get("kind"), meta.get("skills")
    if kind not in KINDS or not isinstance(section, dict):
        raise fail(f"kind {kind!r} with skills section {type(section).__name__}; expected one "
                   f"of {KINDS} and a dict")
    hlc = meta.get("hlc") if kind == "hlc" else None
    if kind == "hlc" and (not isinstance(hlc, dict)
                          or any(k not in hlc for k in ("network", "actor_spec", "config"))):
        raise fail("hlc section lacks network, actor_spec or config")
    lead = "hlc/params/"
    try:
        sf = SkillFile(
            **policy_fields(meta, arrays, path), skill_env=section["skill_env"],
            hand_site=(int(section["hand_site"][0]), str(section["hand_site"][1])), hlc=hlc,
            hlc_params={k[len(lead):]: v for k, v in arrays.items() if k.startswith(lead)},
            hlc_obs_mean=arrays.get("hlc/obs/mean"), hlc_obs_std=arrays.get("hlc/obs/std"))
        _check(sf)
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise fail(f"the stored parameters do not form the stored networks: {err!r}") from err
    return sf


def _check(sf: SkillFile) -> None:
    """ValueError unless the networks map inputs of the declared sizes to the right outputs."""
    d, joints = sf.latent_size, sf.action_size
    if int(sf.skill_env.get("latent_size", d)) != d:
        raise ValueError(f"skill env latent size {sf.skill_env['latent_size']}, network {d}")
    out = sf.policy()(np.zeros(sf.obs_size), np.ones(d) / np.sqrt(d))
    if out.shape != (joints,):
        raise ValueError(f"skill actor outputs {out.shape} for {joints} joints")
    if sf.hlc is not None:
        size = sum(int(s) for _, s in sf.hlc["actor_spec"]["terms"])
        if sf.hlc_obs_mean is None or sf.hlc_obs_mean.shape != (size,) \
                or size != sf.obs_size + 3:
            raise ValueError(f"hlc obs size {size}, skill obs {sf.obs_size} + 3 command")
        a = sf.hlc_policy()(np.zeros(size))
        if a.shape != (d,):
            raise ValueError(f"hlc actor outputs {a.shape}, expected ({d},)")


def skill_file_from_run(run_dir: str | os.PathLike) -> SkillFile:
    """The ``SkillFile`` of a skill run's or an hlc run's newest checkpoint (an hlc run's file
    holds the frozen skill policy of its skill run too). Builds the skill env, compiles
    nothing."""
    from ghost_jax.runs import read_run_config, run_kind

    run_dir = Path(run_dir)
    kind = run_kind(read_run_config(run_dir))
    if kind == "skills":
        return _skills_from_run(run_dir)[0]
    if kind == "hlc":
        return _hlc_from_run(run_dir)
    raise PolicyFileError(f"{run_dir}: a {kind!r} run, expected a skills or hlc run")


def _skills_from_run(run_dir: Path) -> tuple[SkillFile, Any]:
    """(the file, the run's ``SkillEnv``)."""
    from ghost_jax.robots import load_robot
    from ghost_jax.skills.run import load_skills

    cfg, trainer, state, env = load_skills(run_dir)
    norm = trainer.cfg.normalize_obs
    iteration = int(state.iteration)
    return build_skill_file(
        trainer.cfg.network, jax_to_numpy(state.ppo.params), load_robot(cfg.robot), cfg.env,
        cfg.skill_env, env.actor_spec, env.hand_site,
        obs_mean=np.asarray(state.actor_norm.mean) if norm else None,
        obs_std=np.asarray(state.actor_norm.std) if norm else None,
        source={"run_dir": str(run_dir.resolve()), "iteration": iteration,
                "env_steps": iteration * trainer.cfg.steps_per_iteration,
                "motions": list(cfg.motions) or ["builtin"], "motion_fps": cfg.motion_fps}), env


def _hlc_from_run(run_dir: Path) -> SkillFile:

    from ghost_jax.nets.actor_critic import make_actor_critic
    from ghost_jax.skills.hlc import make_hlc_env
    from ghost_jax.skills.hlc_run import read_hlc_config

    cfg = read_hlc_config(run_dir)
    if not cfg.skills:
        raise PolicyFileError(f"{run_dir}: the hlc run names no skill run")
    sf, env = _skills_from_run(Path(cfg.skills))
    dummy = make_hlc_env(env, None, None, None, False, cfg.hlc)  # the specs only
    net = cfg.teacher.network
    network = make_actor_critic(net, dummy.actor_spec.size, dummy.critic_spec.size,
                                sf.latent_size)
    step, saved = restore_actor(run_dir, network, dummy.actor_spec.size)
    norm = cfg.teacher.normalize_obs
    iteration = int(saved["iteration"])
    return with_hlc(sf, net, saved["ppo"]["params"], dummy.actor_spec, cfg.hlc,
                    obs_mean=saved["actor_norm"]["mean"] if norm else None,
                    obs_std=saved["actor_norm"]["std"] if norm else None,
                    source={"run_dir": str(run_dir.resolve()), "checkpoint": int(step),
                            "iteration": iteration,
                            "env_steps": iteration * cfg.teacher.steps_per_iteration})


def jax_to_numpy(tree: Any) -> Any:
    """A pytree of device arrays as nested dicts of NumPy arrays."""
    import jax

    return jax.tree.map(np.asarray, jax.device_get(tree))


def export_skills(run_dir: str | os.PathLike, out_path: str | os.PathLike) -> SkillFile:
    """Export a skill or hlc run's newest checkpoint to ``out_path``; returns the file."""
    sf = skill_file_from_run(run_dir)
    save_skill_file(sf, out_path)
    return dataclasses.replace(sf, path=Path(out_path))


def is_skill_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an ``.npz`` of this format (reads only its metadata)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["meta"][()])).get("format") == FORMAT
    except Exception:  # not a readable npz with JSON meta: not a skill file
        return False


__all__ = ["FORMAT", "NumpySkillPolicy", "SkillFile", "build_skill_file", "export_skills",
           "is_skill_file", "load_skill_file", "save_skill_file", "skill_file_from_run",
           "with_hlc"]
