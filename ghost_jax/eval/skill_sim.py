"""A LaCoLoco skill policy (and its high-level controller) in CPU MuJoCo.

``SkillRunner`` plays an exported ``SkillFile`` in ``mujoco.MjData`` (float64, CPU). The actor
observation is the skill env's own (``skills.env.actor_observation`` on
``physics.robot_kinematics`` of the MjData fields, in one jitted JAX function on the CPU), the
foot forces are ``physics.contact_summary`` of the same pair sensors, and the HLC's command is
``skills.hlc.task_obs``; the POLICIES run in NumPy. Resets put the robot in its default pose
(the skill env's default-pose reset without noise), steps follow ``SkillEnv.advance``
(``ctrl = q0 + s·clip(a)`` held for ``control_dt / physics_dt`` substeps, the env's fall / tilt
/ NaN terminations, a foot-force violation when a foot pushes more than
``foot_force_factor`` × body weight).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ghost_jax import math as gmath
from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TaskParams
from ghost_jax.envs.physics import contact_summary, physics_ids, robot_kinematics, tracking_model
from ghost_jax.eval.mujoco_obs import control_period, sensed
from ghost_jax.export.policy_file import PolicyFileError
from ghost_jax.export.skill_file import SkillFile
from ghost_jax.robots import load_robot


class _Sensors(NamedTuple):
    sensordata: jax.Array


@dataclasses.dataclass
class SkillStep:
    """One control step: per-foot force (2,) N, whether it broke the foot-force constraint,
    the palm position (3,), termination and its cause (``fall``, ``tilt``, ``nan``)."""

    foot_force: np.ndarray
    violation: bool
    hand_pos: np.ndarray
    terminated: bool
    cause: str | None


@functools.cache
def make_skill_observer(robot: str, cfg, actor_spec, history_frames: int):
    """Jitted ``(observe, initial_history, status)`` of the skill env's layout.

    ``observe(sensed, q0, last_action, history, key, noise) -> (obs (O,), history)`` is
    ``SkillEnv._observe``'s actor half; ``initial_history(sensed, q0)`` the reset's
    (``cfg.buffer_frames`` rows); ``status(sensed, sensordata) -> (foot_force (2,),
    anchor height, anchor up-z)``.
    """
    from ghost_jax.skills.env import actor_observation

    spec = load_robot(robot)
    ids = physics_ids(spec, tracking_model(spec))
    num_joints = spec.num_joints

    @jax.jit
    def observe(s, q0, last_action, history, key, noise):
        robot = robot_kinematics(ids, s)
        return actor_observation(actor_spec, history_frames, key, noise, robot, q0,
                                 last_action, history)

    @jax.jit
    def initial_history(s, q0):
        robot = robot_kinematics(ids, s)
        proprio = O.flatten_proprio(O.proprio_terms(robot, q0, jnp.zeros(num_joints)))
        return jnp.tile(proprio, (cfg.buffer_frames, 1))

    @jax.jit
    def status(s, sensordata):
        robot = robot_kinematics(ids, s)
        foot_force, _ = contact_summary(ids, _Sensors(sensordata))
        anchor = ids.anchor_index
        up = gmath.rotate(jnp.array([0.0, 0.0, 1.0]), robot.body_quat[anchor])
        return foot_force, robot.body_pos[anchor, 2], up[2]

    return observe, initial_history, status


@functools.cache
def _task_obs(task: str):
    from ghost_jax.skills.hlc import task_obs

    return jax.jit(lambda pos, quat, target, command: task_obs(task, pos, quat, target,
                                                               command))


class SkillRunner:
    """A ``SkillFile`` in CPU MuJoCo (see the module docstring).

    Args:
      skill_file: the exported skill (or HLC) policy.
      obs_noise: multiple of the training observation noise (0: none).
      seed: seeds the observation noise.
    """

    def __init__(self, skill_file: SkillFile, obs_noise: float = 0.0, seed: int = 0) -> None:
        sf = skill_file
        name = sf.path or "skill policy"
        spec = load_robot(sf.robot)
        if tuple(spec.joint_names) != tuple(sf.joint_names):
            raise PolicyFileError(f"{name}: joint order differs from robot '{sf.robot}'")
        self.sf, self.spec = sf, spec
        self.model = tracking_model(spec)
        self.model.opt.timestep = sf.physics_dt
        self.data = mujoco.MjData(self.model)
        self.cfg = sf.tracking_config()
        self.skill_cfg = sf.skill_env_config()
        self.actor_spec = sf.obs_spec()
        from ghost_jax.skills.env import skill_actor_spec

        if self.actor_spec != skill_actor_spec(self.cfg.history, spec.num_joints):
            raise PolicyFileError(f"{name}: actor ObsSpec disagrees with the skill env's")
        self.hand_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, sf.hand_site[1])
        if self.hand_site < 0:
            raise PolicyFileError(f"{name}: robot '{sf.robot}' has no site {sf.hand_site[1]!r}")
        self.policy = sf.policy()
        self.hlc = sf.hlc_policy() if sf.kind == "hlc" else None
        self.hlc_cfg = sf.hlc_config() if sf.kind == "hlc" else None
        self.q0 = np.asarray(sf.default_joint_pos, np.float64)
        self.scale = np.asarray(sf.action_scale, np.float64)
        params = TaskParams()
        self.force_limit = float(params.constraints.foot_force_factor
                                 * spec.total_mass * 9.81)
        self.noise = {k: jnp.float32(obs_noise * v) for k, v in params.obs_noise.items()}
        self._observe, self._initial_history, self._status = make_skill_observer(
            sf.robot, self.cfg, self.actor_spec, self.cfg.history)
        self.key = jax.random.PRNGKey(seed)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, yaw: float = 0.0) -> np.ndarray:
        """The default pose (facing ``yaw`` rad) at rest; the first observation."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        qpos = np.asarray(self.spec.default_qpos, np.float64).copy()
        qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        d.qpos[:] = qpos
        d.ctrl[:] = self.q0
        mujoco.mj_forward(self.model, d)
        self.steps = 0
        self.last_action = np.zeros(self.sf.action_size)
        self.history = self._initial_history(sensed(d), self.q0)
        return self.observe()

    def observe(self) -> np.ndarray:
        """The actor observation (O,) now (pushes the proprio history)."""
        self.key, k = jax.random.split(self.key)
        obs, self.history = self._observe(sensed(self.data), self.q0,
                                          jnp.asarray(self.last_action, jnp.float32),
                                          self.history, k, self.noise)
        self.obs = np.asarray(obs)
        return self.obs

    @property
    def hand_pos(self) -> np.ndarray:
        return np.array(self.data.site_xpos[self.hand_site])

    # ------------------------------------------------------------------- step
    def apply(self, action: np.ndarray) -> SkillStep:
        """One control period with ``action`` (J,), as ``SkillEnv.advance`` (no reset)."""
        c = self.sf.action_clip
        action = np.clip(np.asarray(action, np.float64), -c, c)
        d = self.data
        is_nan = control_period(self.model, d, self.q0 + self.scale * action, self.sf.substeps,
                                self.cfg.refresh_kinematics)
        self.steps += 1
        self.last_action = action
        force, height, up = (np.asarray(x) for x in self._status(
            sensed(d), np.asarray(d.sensordata, np.float32)))
        causes = {"fall": bool(height < self.skill_cfg.min_anchor_height),
                  "tilt": bool(up < np.cos(self.skill_cfg.max_tilt)), "nan": bool(is_nan)}
        cause = next((k for k, v in causes.items() if v), None)
        self.observe()
        return SkillStep(force, bool(np.max(force) > self.force_limit), self.hand_pos,
                         cause is not None, cause)

    def skill_step(self, z: np.ndarray) -> SkillStep:
        """Act on the current observation under latent ``z`` (d,) and apply the action."""
        return self.apply(self.policy(self.obs, z))

    def command(self, target: np.ndarray) -> np.ndarray:
        """(3,) the reach command: the target relative to the root in its heading frame."""
        q = self.data.qpos
        return np.asarray(_task_obs(self.hlc_cfg.task)(
            jnp.asarray(q[:3], jnp.float32), jnp.asarray(q[3:7], jnp.float32),
            jnp.asarray(target, jnp.float32), jnp.zeros(3, jnp.float32)))

    def hlc_latent(self, target: np.ndarray) -> np.ndarray:
        """The HLC's latent z (d,) = a/‖a‖ for a reach ``target`` (3,) world position."""
        if self.hlc is None:
            raise PolicyFileError(f"{self.sf.path or 'skill policy'}: no high-level controller")
        a = self.hlc(np.concatenate([self.obs, self.command(target)]))
        return a / max(float(np.linalg.norm(a)), 1e-6)  # skills.encoder.normalize


__all__ = ["SkillRunner", "SkillStep", "make_skill_observer"]
