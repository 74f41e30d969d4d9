"""Keypoint inverse kinematics on a MuJoCo model: bounded Levenberg-Marquardt, frame by frame.

Per frame the solver minimises

    sum_k w_k |p_k(q) - t_k|^2 + sum_k v_k |log(R_k(q) R*_k^T)|^2 + lambda |q (-) q_prev|^2

over the floating base and the hinge joints, with ``mj_kinematics`` + ``mj_jac`` for the
keypoints and ``mj_differentiatePos`` for the velocity term (``q (-) q_prev`` is the velocity that
takes the previous frame's solution to ``q`` in one unit of time). Joint limits are box
constraints: hinges at a bound whose gradient points outward are frozen for the step (an active
set), and every step is projected back into the box, so no returned frame leaves the limits.
Each frame starts from the previous frame's solution (warm start).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ghost_jax.robots.spec import FREE_JOINT_DOF, FREE_JOINT_QPOS


@dataclasses.dataclass(frozen=True)
class Keypoint:
    """A robot point matched to a human joint.

    Attributes:
      name: the keypoint (``left_knee``), the key of the human joint map.
      body: the robot body it sits on.
      offset: (3,) point in the body's frame, m.
      weight: weight of its squared position error (1/m^2).
      rot_weight: weight of its squared orientation error (1/rad^2); 0 = position only.
    """

    name: str
    body: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    weight: float = 1.0
    rot_weight: float = 0.0


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Solver settings.

    Attributes:
      iters: Levenberg-Marquardt iterations per frame (warm-started frames).
      first_iters: iterations of the first frame (from the default pose).
      smooth_weight: lambda of the velocity regulariser (per unit of rad^2 or m^2 per frame).
      damping: initial LM damping mu (adapted: /3 on success, x5 on failure).
      tol: stop when a step is shorter than this (rad or m).
      restarts: extra starts of the first frame (hinges uniform within their limits, the
        given base pose), the lowest cost wins: a single start often ends in a local minimum
        (an arm on the wrong branch), and warm starting would carry it through the clip.
      restart_iters: iterations of each start before the best is refined (``first_iters``).
      seed: of the restarts.
    """

    iters: int = 30
    first_iters: int = 200
    smooth_weight: float = 0.02
    damping: float = 1e-3
    tol: float = 1e-7
    restarts: int = 16
    restart_iters: int = 40
    seed: int = 0


class KeypointIK:
    """IK of ``keypoints`` on ``model`` (floating base + hinges in qpos[7:], dof[6:]).

    Args:
      joint_range: (J, 2) limits of the hinges qpos[7:], rad.
    """

    def __init__(self, model: mujoco.MjModel, keypoints: tuple[Keypoint, ...],
                 joint_range: np.ndarray, cfg: IKConfig = IKConfig()) -> None:
        self.model, self.cfg, self.keypoints = model, cfg, keypoints
        self.data = mujoco.MjData(model)
        self.body_ids = np.array([_body_id(model, k.body) for k in keypoints])
        self.offsets = np.array([k.offset for k in keypoints], np.float64)
        self.w_pos = np.sqrt(np.array([k.weight for k in keypoints]))
        self.rot_idx = np.array([i for i, k in enumerate(keypoints) if k.rot_weight > 0], int)
        self.w_rot = np.sqrt(np.array([keypoints[i].rot_weight for i in self.rot_idx]))
        self.lo, self.hi = joint_range[:, 0], joint_range[:, 1]
        self.nv = model.nv
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    # ------------------------------------------------------------------ kinematics
    def points(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) keypoint positions and (K, 3, 3) body rotations at ``qpos`` (nq,)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        rot = self.data.xmat[self.body_ids].reshape(-1, 3, 3)
        return self.data.xpos[self.body_ids] + np.einsum("kab,kb->ka", rot, self.offsets), rot

    def _residual(self, qpos, t_pos, t_quat, q_prev, jac: bool):
        pos, rot = self.points(qpos)
        parts = [(self.w_pos[:, None] * (pos - t_pos)).reshape(-1)]
        for n, i in enumerate(self.rot_idx):
            parts.append(self.w_rot[n] * _rot_error(rot[i], t_quat[i]))
        vel = np.zeros(self.nv)
        if q_prev is not None:
            mujoco.mj_differentiatePos(self.model, vel, 1.0, q_prev, qpos)
            parts.append(np.sqrt(self.cfg.smooth_weight) * vel)
        r = np.concatenate(parts)
        if not jac:
            return r, None
        mujoco.mj_comPos(self.model, self.data)
        rows = []
        for k, body in enumerate(self.body_ids):
            mujoco.mj_jac(self.model, self.data, self._jacp, self._jacr, pos[k], int(body))
            rows.append(self.w_pos[k] * self._jacp)
        for n, i in enumerate(self.rot_idx):
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr,
                              int(self.body_ids[i]))
            rows.append(self.w_rot[n] * self._jacr)
        if q_prev is not None:
            rows.append(np.sqrt(self.cfg.smooth_weight) * np.eye(self.nv))
        return r, np.concatenate(rows)

    # ------------------------------------------------------------------ solver
    def solve_frame(self, q0: np.ndarray, t_pos: np.ndarray, t_quat: np.ndarray,
                    q_prev: np.ndarray | None = None, iters: int | None = None) -> np.ndarray:
        """One frame: (nq,) qpos from the start ``q0`` for targets (K, 3) and (K, 4) wxyz."""
        q = self.project(q0.copy())
        mu = self.cfg.damping
        r, jac = self._residual(q, t_pos, t_quat, q_prev, jac=True)
        cost = r @ r
        hinge = slice(FREE_JOINT_DOF, self.nv)
        for _ in range(iters or self.cfg.iters):
            grad = jac.T @ r
            qh = q[FREE_JOINT_QPOS:]
            blocked = ((qh <= self.lo + 1e-10) & (grad[hinge] > 0)) | (
                (qh >= self.hi - 1e-10) & (grad[hinge] < 0))
            free = np.ones(self.nv)
            free[hinge][blocked] = 0.0
            jf = jac * free
            h = jf.T @ jf
            step = -np.linalg.solve(h + mu * (np.diag(np.diag(h)) + np.eye(self.nv)),
                                    jf.T @ r) * free
            q_new = q.copy()
            mujoco.mj_integratePos(self.model, q_new, step, 1.0)
            q_new = self.project(q_new)
            r_new, _ = self._residual(q_new, t_pos, t_quat, q_prev, jac=False)
            cost_new = r_new @ r_new
            if cost_new < cost:
                q, mu = q_new, max(mu / 3.0, 1e-9)
                done = cost - cost_new < 1e-12 * max(cost, 1e-12) or np.abs(step).max() < \
                    self.cfg.tol
                r, jac = self._residual(q, t_pos, t_quat, q_prev, jac=True)
                cost = r @ r
                if done:
                    break
            else:
                mu *= 5.0
                if mu > 1e8:
                    break
        return q

    def project(self, qpos: np.ndarray) -> np.ndarray:
        """Clamp the hinges into their limits and renormalise the base quaternion (in place)."""
        qpos[FREE_JOINT_QPOS:] = np.clip(qpos[FREE_JOINT_QPOS:], self.lo, self.hi)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        return qpos

    def cost(self, qpos: np.ndarray, t_pos: np.ndarray, t_quat: np.ndarray) -> float:
        """The keypoint part of the objective at ``qpos`` (no velocity term)."""
        r, _ = self._residual(qpos, t_pos, t_quat, None, jac=False)
        return float(r @ r)

    def first_frame(self, q_init: np.ndarray, t_pos: np.ndarray, t_quat: np.ndarray
                    ) -> np.ndarray:
        """The best of ``1 + cfg.restarts`` solves of one frame (see :class:`IKConfig`)."""
        rng = np.random.default_rng(self.cfg.seed)
        starts = [q_init]
        for _ in range(self.cfg.restarts):
            q = q_init.copy()
            q[FREE_JOINT_QPOS:] = rng.uniform(self.lo, self.hi)
            starts.append(q)
        sols = [self.solve_frame(q, t_pos, t_quat, None, self.cfg.restart_iters) for q in starts]
        best = min(sols, key=lambda q: self.cost(q, t_pos, t_quat))
        return self.solve_frame(best, t_pos, t_quat, None, self.cfg.first_iters)

    def solve(self, q_init: np.ndarray, t_pos: np.ndarray, t_quat: np.ndarray) -> np.ndarray:
        """All frames: (T, nq) qpos for targets (T, K, 3) and (T, K, 4) wxyz, the first by
        :meth:`first_frame`, each later one warm-started from the previous solution and
        regularised towards it."""
        out = np.empty((t_pos.shape[0], self.model.nq))
        q = self.first_frame(q_init, t_pos[0], t_quat[0])
        out[0] = q
        for t in range(1, t_pos.shape[0]):
            q = self.solve_frame(q, t_pos[t], t_quat[t], out[t - 1])
            out[t] = q
        return out


def _rot_error(rot: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
    """(3,) world-frame rotation vector of ``R R*^T`` (current relative to the target)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, rot.reshape(-1))
    conj = target_quat * np.array([1.0, -1.0, -1.0, -1.0])
    d = np.empty(4)
    mujoco.mju_mulQuat(d, q, conj)
    if d[0] < 0:
        d = -d
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, d, 1.0)
    return vel


def _body_id(model: mujoco.MjModel, name: str) -> int:
    idx = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if idx < 0:
        raise ValueError(f"keypoint body '{name}' is not a body of the robot model")
    return int(idx)
