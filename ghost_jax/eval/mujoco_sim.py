"""CPU MuJoCo playback of an exported policy, and sim-to-sim (MJX -> MuJoCo) evaluation.

``MujocoRunner`` plays one clip at a time in ``mujoco.MjData`` (float64, CPU). The actor
observation is built by the env's own functions (``physics.robot_kinematics`` on the MjData
fields, ``observations.proprio_terms / reference_terms / history_terms``, ``ObsSpec.concat``)
in one jitted JAX function on the CPU; the POLICY runs in NumPy (``PolicyFile.policy()``).
A student file (``StudentFile``) plays its student instead: the clips are encoded to latents
once, and each step it acts on the latent at the reference's current frame, the newest H
frames of the proprio history the observation code keeps (the env's ``state.info.history``,
kept ``StudentFile.tracking_config().buffer_frames`` long; the student normalises them with its
statistics) and DDIM noise x_T from a NumPy generator seeded by ``(Perturbation.seed, clip)``.
Resets follow ``TrackingEnv.reset_at`` without noise, steps follow ``TrackingEnv.step``
(clip, ``ctrl = q0 + s·a`` held for ``control_dt / physics_dt`` substeps, kinematics refreshed,
the env's termination rules). ``evaluate_mujoco`` returns the same per-clip and overall metrics
as ``mjx_eval.summarize`` plus per-step E_mpkpe curves (``series``) for reports.

Perturbations (``Perturbation``) for robustness tests: root velocity kicks every N s, friction
and mass scale, observation noise (a multiple of the training noise), action latency.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
import zlib
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TaskParams, TerminationParams
from ghost_jax.envs.physics import physics_ids, tracking_model
from ghost_jax.envs.tracking import TERMINATION_METRICS
from ghost_jax.eval.metrics import STEP_METRICS
from ghost_jax.eval.mjx_eval import summarize_clips
from ghost_jax.eval.mujoco_obs import (
    Sensed,
    control_period,
    make_observer,
    reference_state,
    sensed,
)
from ghost_jax.export.policy_file import PolicyFile, PolicyFileError
from ghost_jax.export.student_file import StudentFile, library_latents, policy_kind, read_policy
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.library import (
    CLIP_END_TOL,
    DEFAULT_FPS,
    MotionLibrary,
    build_library,
)
from ghost_jax.robots import load_robot


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Sim-to-sim perturbations (all off by default).

    Attributes:
      push_interval: s between root velocity kicks (None: no pushes). A kick adds a uniform
        ±``push_lin_vel`` / ±``push_ang_vel`` to the free joint's qvel (as the env's pushes).
      friction_scale: multiplies the sliding friction of every contact pair.
      mass_scale: multiplies every body's mass and inertia.
      obs_noise: multiple of the default training observation noise (``TaskParams.obs_noise``).
      action_latency: control steps between the policy's output and its application.
      seed: seeds pushes and observation noise.
    """

    push_interval: float | None = None
    push_lin_vel: tuple[float, float, float] = (0.5, 0.5, 0.2)
    push_ang_vel: tuple[float, float, float] = (0.52, 0.52, 0.78)
    friction_scale: float = 1.0
    mass_scale: float = 1.0
    obs_noise: float = 0.0
    action_latency: int = 0
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def changed(self) -> dict[str, Any]:
        """The settings that differ from the defaults (the seed aside)."""
        default = Perturbation().to_dict()
        return {k: v for k, v in self.to_dict().items() if k != "seed" and v != default[k]}


@dataclasses.dataclass
class StepResult:
    """One control step: errors (``STEP_METRICS`` names), termination and its cause."""

    metrics: dict[str, float]
    terminated: bool
    truncated: bool
    cause: str | None
    time: float


class MujocoRunner:
    """An exported policy in CPU MuJoCo on the clips of ``lib`` (see module docstring)."""

    def __init__(self, policy_file: PolicyFile, lib: MotionLibrary,
                 perturb: Perturbation = Perturbation(),
                 termination: TerminationParams = TerminationParams()) -> None:
        pf = policy_file
        name = pf.path or "policy"
        spec = load_robot(pf.robot)
        if tuple(spec.joint_names) != tuple(pf.joint_names):
            raise PolicyFileError(f"{name}: joint order differs from robot '{pf.robot}'")
        if spec.model_hash != pf.model_hash:
            warnings.warn(f"{name}: robot '{pf.robot}' MJCF changed since export "
                          "(model hash differs); playing anyway", stacklevel=2)
        self.pf, self.lib, self.perturb, self.termination = pf, lib, perturb, termination
        self.spec = spec
        self.model = tracking_model(spec)
        if not np.isclose(self.model.opt.timestep, pf.physics_dt):
            warnings.warn(f"model timestep {self.model.opt.timestep} != exported physics dt "
                          f"{pf.physics_dt}; using the exported one", stacklevel=2)
            self.model.opt.timestep = pf.physics_dt
        self.ids = physics_ids(spec, self.model)
        self._apply_model_perturbation()
        self.data = mujoco.MjData(self.model)
        self.cfg = pf.tracking_config()
        self.actor_spec = pf.obs_spec()
        if self.actor_spec != O.actor_spec(self.cfg, spec.num_joints):
            raise PolicyFileError(f"{name}: actor ObsSpec disagrees with its env config")
        self.policy = pf.policy()
        self.student = pf.student() if isinstance(pf, StudentFile) else None
        self.latents = library_latents(pf, lib) if self.student is not None else None
        # A styled student's per-frame style latents (library order) and strength: by default
        # the motion latents it was distilled with and the exported α; ``cli.perform`` sets
        # the audio adapter's latents of a song and the user's α.
        self.style_latents = self.latents if self.styled else None
        self.alpha: float | None = None
        self.q0 = np.asarray(pf.default_joint_pos, np.float64)
        self.scale = np.asarray(pf.action_scale, np.float64)
        self.joint_range = jnp.asarray(spec.joint_range, jnp.float32)
        self._observe, self._initial_history, self._evaluate = make_observer(
            pf.robot, self.cfg, self.actor_spec)
        noise = TaskParams().obs_noise
        self.noise = {k: jnp.float32(perturb.obs_noise * v) for k, v in noise.items()}
        self.push_every = (None if perturb.push_interval is None else
                           max(1, round(perturb.push_interval / pf.control_dt)))
        self.reset(0)

    @property
    def styled(self) -> bool:
        """A content + style student (it acts on a style latent too)."""
        return self.student is not None and self.pf.arch.style_dim > 0

    def _apply_model_perturbation(self) -> None:
        p, m = self.perturb, self.model
        if p.friction_scale != 1.0:
            m.pair_friction[:, :2] *= p.friction_scale
            m.geom_friction[:, 0] *= p.friction_scale
        if p.mass_scale != 1.0:
            m.body_mass[1:] *= p.mass_scale
            m.body_inertia[1:] *= p.mass_scale
            mujoco.mj_setConst(m, mujoco.MjData(m))  # subtree masses, inverse weights

    # ------------------------------------------------------------------ state
    def clip_duration(self, clip: int | None = None) -> float:
        c = self.clip if clip is None else clip
        return float((int(self.lib.clip_length[c]) - 1) / self.lib.fps)

    def reference_qpos(self, t: float | None = None) -> np.ndarray:
        """(nq,) the reference pose of the current clip at ``t`` (default: now)."""
        root_pos, root_quat, joint_pos, _ = reference_state(
            self.lib, self.clip, jnp.float32(self.time if t is None else t), self.joint_range)
        qpos = np.array(self.model.qpos0)
        qpos[:3], qpos[3:7] = np.asarray(root_pos), np.asarray(root_quat)
        qpos[self.spec.qpos_adr] = np.asarray(joint_pos)
        return qpos

    def _sense(self) -> Sensed:
        return sensed(self.data)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, clip: int, time: float,
                  history: np.ndarray | None = None) -> None:
        """Put the robot at ``qpos`` (nq,), ``qvel`` (nv,) on ``clip`` at reference ``time``.

        Kinematics are refreshed (``mj_forward``); ``history`` (H_buf, P) defaults to the
        reset's.
        The next ``observe`` builds the observation of this state.
        """
        self.clip, self.time, self.start_time, self.steps = int(clip), float(time), float(time), 0
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, self.data)
        self.history = (self._initial_history(self._sense(), self.q0) if history is None
                        else jnp.asarray(history, jnp.float32))
        self._restart_episode()

    def observe(self, last_action: np.ndarray) -> np.ndarray:
        """Build the actor observation at the current state (updates the history)."""
        self.key, k = jax.random.split(self.key)
        obs, self.history = self._observe(
            self.lib, self._sense(), self.q0, self.clip, jnp.float32(self.time),
            jnp.asarray(last_action, jnp.float32), self.history, k, self.noise)
        self.obs = np.asarray(obs)
        return self.obs

    def reset(self, clip: int, t: float = 0.0) -> np.ndarray:
        """Start ``clip`` at reference time ``t`` (``reset_at`` without noise); the first obs."""
        self.clip, self.time, self.start_time, self.steps = int(clip), float(t), float(t), 0
        # seeded by clip name: a clip's result does not depend on the clips before it
        name = zlib.crc32(self.lib.clip_names[self.clip].encode())
        self.noise_rng = np.random.default_rng((self.perturb.seed, name))  # student x_T
        self.rng = np.random.default_rng((self.perturb.seed, name, 1))  # pushes
        self.key = jax.random.fold_in(jax.random.PRNGKey(self.perturb.seed), name)  # obs noise
        d = self.data
        mujoco.mj_resetData(self.model, d)
        root_pos, root_quat, joint_pos, qvel = reference_state(
            self.lib, self.clip, jnp.float32(t), self.joint_range)
        d.qpos[:3], d.qpos[3:7] = np.asarray(root_pos), np.asarray(root_quat)
        d.qpos[self.spec.qpos_adr] = np.asarray(joint_pos)
        d.qvel[:] = np.asarray(qvel)
        d.ctrl[:] = np.asarray(joint_pos)
        mujoco.mj_forward(self.model, d)
        self.history = self._initial_history(self._sense(), self.q0)
        self._restart_episode()
        return self.observe(self.last_action)

    def _restart_episode(self) -> None:
        """Zero last action and latency queue (as an env reset)."""
        zero = np.zeros(self.pf.action_size)
        self.pending = [zero] * self.perturb.action_latency
        self.last_action = zero

    def errors(self) -> tuple[dict[str, float], list[bool]]:
        """Tracking errors (``STEP_METRICS``) and the four termination tests, now."""
        metrics, causes = self._evaluate(self.lib, self._sense(), self.clip,
                                         jnp.float32(self.time), self.termination)
        return {k: float(v) for k, v in metrics.items()}, np.asarray(causes).tolist()

    # ------------------------------------------------------------------- step
    def act(self, obs: np.ndarray | None = None) -> np.ndarray:
        """The policy's action (J,) for ``obs`` (default: the current observation).

        A student acts on the current latent and proprio history instead (``obs`` unused).
        """
        if self.student is not None:
            return self.student_act()
        return np.asarray(self.policy(self.obs if obs is None else obs), np.float64)

    def student_act(self) -> np.ndarray:
        """The student's action (J,): latent (1, L) of the reference frame now (as
        ``dagger.student_inputs``), the newest H proprio frames (1, H·P), fresh x_T (1, J);
        a styled student also the style latent of that frame and ``alpha``."""
        lib, c = self.lib, self.clip
        frame = np.clip(np.round(np.float32(self.time) * np.float32(lib.fps)), 0,
                        int(lib.clip_length[c]) - 1)
        latent = self.latents[int(lib.clip_start[c]) + int(frame)][None]
        proprio = np.asarray(self.history[: self.pf.proprio_history], np.float32).reshape(1, -1)
        noise = self.noise_rng.standard_normal((1, self.pf.action_size), np.float32)
        style = None
        if self.styled:
            style = self.style_latents[int(lib.clip_start[c]) + int(frame)][None]
        return np.asarray(self.student.act(latent, proprio, noise, style, self.alpha)[0],
                          np.float64)

    def apply(self, action: np.ndarray) -> StepResult:
        """One control period with ``action`` (J,), as ``TrackingEnv.step`` without reset."""
        action = np.clip(np.asarray(action, np.float64), -self.pf.action_clip,
                         self.pf.action_clip)
        applied = action
        if self.perturb.action_latency:
            self.pending.append(action)
            applied = self.pending.pop(0)
        m, d = self.model, self.data
        if self.push_every is not None and self.steps > 0 and self.steps % self.push_every == 0:
            half = np.concatenate([self.perturb.push_lin_vel, self.perturb.push_ang_vel])
            d.qvel[:6] += half * self.rng.uniform(-1.0, 1.0, 6)
        is_nan = control_period(m, d, self.q0 + self.scale * applied, self.pf.substeps,
                                self.cfg.refresh_kinematics)
        self.steps += 1
        self.time = self.start_time + self.steps * self.pf.control_dt
        metrics, causes = self.errors()
        causes = [*causes, is_nan]
        cause = next((TERMINATION_METRICS[i] for i, c in enumerate(causes) if c), None)
        terminated = cause is not None
        truncated = self.time >= self.clip_duration() - CLIP_END_TOL and not terminated
        self.last_action = action
        self.observe(action)
        return StepResult(metrics, terminated, truncated, cause, self.time)

    def step(self) -> StepResult:
        """Act on the current observation and apply the action."""
        return self.apply(self.act())

    def rollout(self, clip: int, max_steps: int | None = None, stop_on_done: bool = True,
                on_step: Callable[[MujocoRunner, StepResult], None] | None = None) -> dict:
        """Play ``clip`` from its first frame: per-step records, each (T,) float32.

        Stops at the first termination or the clip's end (``stop_on_done``), or after
        ``max_steps``. Keys: ``STEP_METRICS``, ``done``, ``termination``, ``truncation``, and
        ``cause`` (the first termination's name or None).
        """
        self.reset(clip)
        limit = max_steps if max_steps is not None else int(self.lib.clip_length[clip]) + 1
        rec: dict[str, list] = {k: [] for k in (*STEP_METRICS, "termination", "truncation")}
        cause = None
        for _ in range(limit):
            r = self.step()
            for k in STEP_METRICS:
                rec[k].append(r.metrics[k])
            rec["termination"].append(float(r.terminated))
            rec["truncation"].append(float(r.truncated))
            cause = cause or r.cause
            if on_step is not None:
                on_step(self, r)
            if stop_on_done and (r.terminated or r.truncated):
                break
        out: dict[str, Any] = {k: np.asarray(v, np.float32) for k, v in rec.items()}
        out["done"] = np.maximum(out["termination"], out["truncation"])
        out["cause"] = cause
        return out


def motion_library(clips: Sequence[MotionClip] | MotionLibrary, robot: str) -> MotionLibrary:
    if isinstance(clips, MotionLibrary):
        return clips
    return build_library(list(clips), load_robot(robot), DEFAULT_FPS)


_WORKER_RUNNER: MujocoRunner | None = None  # one per pool process, built by _init_worker


def _init_worker(pf: PolicyFile, lib: MotionLibrary, perturb: Perturbation) -> None:
    global _WORKER_RUNNER
    _WORKER_RUNNER = MujocoRunner(pf, lib, perturb)


def _rollout_in_worker(clip: int, max_steps: int | None) -> dict[str, Any]:
    assert _WORKER_RUNNER is not None, "pool process without a runner"
    return _WORKER_RUNNER.rollout(clip, max_steps)


def _rollouts(pf: PolicyFile, lib: MotionLibrary, perturb: Perturbation,
              max_steps: int | None, workers: int) -> list[dict[str, Any]]:
    """One rollout per clip, in library order; ``workers`` > 1 plays clips in that many
    processes (spawned: JAX is not fork-safe), each with its own runner. Every clip's noise is
    seeded by its name, so the result does not depend on ``workers``."""
    workers = min(workers, lib.num_clips)
    if workers <= 1:
        runner = MujocoRunner(pf, lib, perturb)
        return [runner.rollout(c, max_steps) for c in range(lib.num_clips)]
    import concurrent.futures
    import multiprocessing

    with concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker, initargs=(pf, lib, perturb)) as pool:
        return list(pool.map(_rollout_in_worker, range(lib.num_clips),
                             [max_steps] * lib.num_clips))


def evaluate_mujoco(policy_file: PolicyFile | str | os.PathLike,
                    clips: Sequence[MotionClip] | MotionLibrary,
                    perturb: Perturbation = Perturbation(),
                    max_steps: int | None = None, workers: int = 1) -> dict:
    """Every clip once from its first frame in CPU MuJoCo; ``mjx_eval.summarize``'s format.

    ``workers`` > 1 plays the clips in that many processes (same result, clip seeds by name).
    Returns ``{"overall": {...}, "clips": {name: {...}}}`` exactly as the MJX evaluation, plus
    ``sim``, ``kind`` (``teacher`` or ``student``), ``perturb`` (all settings), ``perturbed``
    (the non-default ones), ``policy``, ``control_dt`` and ``series`` (name -> ``mpkpe`` per
    step (T,), ``cause`` of termination or None).
    """
    pf = policy_file if isinstance(policy_file, PolicyFile) else read_policy(policy_file)
    lib = motion_library(clips, pf.robot)
    rollouts = _rollouts(pf, lib, perturb, max_steps, workers)
    num_steps = max(len(r["done"]) for r in rollouts)
    records = {}
    for k in (*STEP_METRICS, "termination", "truncation", "done"):
        cols = []
        for r in rollouts:
            x = r[k]
            fill = x[-1] if k in STEP_METRICS or k == "done" else 0.0
            cols.append(np.concatenate([x, np.full(num_steps - len(x), fill, np.float32)]))
        records[k] = np.stack(cols, axis=1)  # (T, C)
    result = summarize_clips(records, lib, pf.control_dt)
    result.update(
        sim="mujoco", policy=str(pf.path) if pf.path else None, kind=policy_kind(pf),
        perturb=perturb.to_dict(),
        perturbed=perturb.changed(),
        control_dt=pf.control_dt,
        series={name: {"mpkpe": [round(float(v), 5) for v in r["error/mpkpe"]],
                       "cause": r["cause"]}
                for name, r in zip(lib.clip_names, rollouts, strict=True)},
    )
    return result


__all__ = ["MujocoRunner", "Perturbation", "StepResult", "evaluate_mujoco",
           "motion_library"]
