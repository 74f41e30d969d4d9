"""The env's observation, error and termination code applied to CPU MuJoCo data.

``MujocoRunner`` (``mujoco_sim``) builds observations with these jitted functions, which call
the env's own code (``physics.robot_kinematics`` on the MjData fields, the
``observations`` terms, ``ObsSpec.concat``, ``rewards.termination_causes``), so playback and
training share one observation spec and one set of rules.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from ghost_jax import math as gmath
from ghost_jax.envs import observations as O
from ghost_jax.envs.physics import physics_ids, robot_kinematics, tracking_model
from ghost_jax.envs.rewards import termination_causes
from ghost_jax.eval.metrics import step_metrics
from ghost_jax.motion.library import MotionLibrary, frame_at
from ghost_jax.robots import load_robot


@struct.dataclass
class Sensed:
    """The MjData fields ``robot_kinematics`` reads (a pytree, so it can enter jit)."""

    qpos: jax.Array  # (nq,)
    qvel: jax.Array  # (nv,)
    xpos: jax.Array  # (nbody, 3)
    xquat: jax.Array  # (nbody, 4)
    cdof: jax.Array  # (nv, 6)
    subtree_com: jax.Array  # (nbody, 3)


def sensed(data: mujoco.MjData) -> Sensed:
    """Copy the kinematic fields of ``data`` (call after ``mj_forward`` or ``mj_comPos``)."""
    return Sensed(*(np.array(getattr(data, f.name), np.float32)
                    for f in dataclasses.fields(Sensed)))


def control_period(model: mujoco.MjModel, data: mujoco.MjData, ctrl: np.ndarray,
                   substeps: int, refresh_kinematics: bool) -> bool:
    """Hold PD targets ``ctrl`` (J,) for ``substeps`` physics steps, as the env's step does
    (kinematics refreshed after when ``refresh_kinematics``); True if the physics went NaN
    (MuJoCo's bad-acceleration warning fired or the state is not finite)."""
    data.ctrl[:] = ctrl
    bad_before = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    for _ in range(substeps):
        mujoco.mj_step(model, data)
    if refresh_kinematics:
        mujoco.mj_forward(model, data)
    return (data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > bad_before
            or not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))))


@functools.cache
def make_observer(robot: str, cfg, actor_spec):
    """Jitted ``(observe, initial_history, evaluate)`` for one env layout.

    ``observe(lib, sensed, q0, clip, t, last_action, history, key, noise) -> (obs (A,),
    history (H_buf, P))`` is ``TrackingEnv._observe``'s actor half; ``initial_history(sensed,
    q0)`` the reset's history (``cfg.buffer_frames`` rows); ``evaluate(lib, sensed, clip, t,
    term) -> (metrics, causes (4,))`` the step's errors and terminations. Cached per (robot,
    TrackingConfig, ObsSpec), so runners of one policy share the compiled functions.
    """
    spec = load_robot(robot)
    ids = physics_ids(spec, tracking_model(spec))
    num_joints = spec.num_joints
    anchor = ids.anchor_index
    offsets = np.asarray(cfg.future_steps, np.float32) * cfg.control_dt

    @jax.jit
    def observe(lib, s, q0, clip, t, last_action, history, key, noise):
        robot = robot_kinematics(ids, s)
        future = frame_at(lib, clip, t + offsets)
        proprio = O.proprio_terms(robot, q0, last_action)
        reference = O.reference_terms(robot, future, anchor, with_anchor_pos=True)
        noisy = O.add_noise(key, {**proprio, **reference}, noise)
        history = O.push_history(history, O.flatten_proprio(noisy))
        parts = dict(noisy)
        if cfg.history > 1:  # the actor's H of the buffer's H_buf frames
            parts.update(O.history_terms(history[: cfg.history], num_joints))
        return actor_spec.concat(parts), history

    @jax.jit
    def initial_history(s, q0):
        robot = robot_kinematics(ids, s)
        proprio = O.flatten_proprio(O.proprio_terms(robot, q0, jnp.zeros(num_joints)))
        return jnp.tile(proprio, (cfg.buffer_frames, 1))

    @jax.jit
    def evaluate(lib, s, clip, t, term):
        robot = robot_kinematics(ids, s)
        ref = frame_at(lib, clip, t)
        return step_metrics(robot, ref, anchor), termination_causes(robot, ref, ids, term)

    return observe, initial_history, evaluate


@jax.jit
def reference_state(lib: MotionLibrary, clip, t, joint_range):
    """(root_pos, root_quat, joint_pos, qvel) of ``TrackingEnv.reset_at`` without noise."""
    ref = frame_at(lib, clip, t)
    root_quat = gmath.normalize(ref.root_quat)
    joint_pos = jnp.clip(ref.joint_pos, joint_range[:, 0], joint_range[:, 1])
    qvel = jnp.concatenate([ref.root_lin_vel, gmath.inv_rotate(ref.root_ang_vel, root_quat),
                            ref.joint_vel])
    return ref.root_pos, root_quat, joint_pos, qvel
