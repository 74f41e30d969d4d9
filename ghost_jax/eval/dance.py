"""Dance scores of a motion against its music: beat alignment beside foot sliding.

* **BAS** (``beats.beat_alignment_score``): music beats against the kinematic beats of the
  tracked bodies (``beats.motion_beats``), σ = 0.05 s, averaged over the music beats
  (Bailando's code), and the other direction (``bas_over_motion``) beside it.
* **Kinematic foot skating** (``text_motion.metrics.foot_skating``, the text-motion
  evaluator's): a foot is in contact where its sole site is below 5 cm at t and t + 1;
  ``skate_speed`` is its mean horizontal speed there (m/s), ``skate_ratio`` the share faster
  than 0.1 m/s.
* **Physical foot sliding** (simulated robots only): a foot is in contact where the simulator's
  foot-floor normal force (``physics.contact_summary``) exceeds ``CONTACT_FORCE`` N at t and
  t + 1; ``slide_speed`` / ``slide_ratio`` as above over those steps, ``contact_share`` the
  share of foot-steps in contact. A foot the height rule calls grounded may be off the floor
  in the simulator (or press it from 6 cm up with a thick sole); the force rule is what the
  floor felt.

``DanceRecorder`` / ``record_dance`` keep what these scores read while a policy plays in CPU
MuJoCo (``mujoco_sim.MujocoRunner``); ``dance_scores`` scores any (T, K, 3) body and
(T, 2, 3) foot positions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ghost_jax.eval.beats import BAS_SIGMA_S, beat_alignment_score, motion_beats
from ghost_jax.eval.text_motion.metrics import SKATE_SPEED, MetricInputError, foot_skating

CONTACT_FORCE = 20.0  # N per foot (the G1 weighs ~35 kg: ~340 N on both feet standing)


def contact_sliding(feet_pos: np.ndarray, foot_force: np.ndarray, fps: float,
                    force_threshold: float = CONTACT_FORCE,
                    speed_threshold: float = SKATE_SPEED) -> dict[str, float]:
    """``slide_speed`` (m/s), ``slide_ratio`` and ``contact_share`` of (T, F, 3) sole positions
    with (T, F) normal forces (N); NaN speed and ratio when no foot ever presses the floor."""
    feet_pos = np.asarray(feet_pos, np.float64)
    force = np.asarray(foot_force, np.float64)
    if feet_pos.ndim != 3 or feet_pos.shape[2] != 3 or feet_pos.shape[0] < 2:
        raise MetricInputError(f"foot positions must be (T >= 2, F, 3), got {feet_pos.shape}")
    if force.shape != feet_pos.shape[:2]:
        raise MetricInputError(f"foot forces of shape {force.shape}, positions "
                               f"{feet_pos.shape}: expected (T, F)")
    if not (np.all(np.isfinite(feet_pos)) and np.all(np.isfinite(force))):
        raise MetricInputError("foot positions or forces hold non-finite values")
    on = force > force_threshold
    contact = on[1:] & on[:-1]
    speed = np.linalg.norm(np.diff(feet_pos[..., :2], axis=0), axis=-1) * fps
    if not contact.any():
        return {"slide_speed": float("nan"), "slide_ratio": float("nan"), "contact_share": 0.0}
    return {"slide_speed": float(speed[contact].mean()),
            "slide_ratio": float(np.mean(speed[contact] > speed_threshold)),
            "contact_share": float(contact.mean())}


def dance_scores(body_pos: np.ndarray, feet_pos: np.ndarray, fps: float,
                 music_beats: np.ndarray, foot_force: np.ndarray | None = None) -> dict:
    """BAS (both directions), kinematic skating and, given forces, physical sliding.

    Args:
      body_pos: (T, K, 3) tracked-body positions (m) at ``fps``.
      feet_pos: (T, 2, 3) sole-site positions (m).
      fps: frame rate of both.
      music_beats: (B,) music beat times (s) inside the motion's span.
      foot_force: (T, 2) foot-floor normal forces (N), simulated motions only.
    """
    kin = motion_beats(body_pos, fps)
    music = np.asarray(music_beats, np.float64)
    out: dict[str, Any] = {
        "bas": beat_alignment_score(music, kin, BAS_SIGMA_S, "music"),
        "bas_over_motion": (beat_alignment_score(music, kin, BAS_SIGMA_S, "motion")
                            if len(kin) else 0.0),
        "music_beats": len(music), "motion_beats": len(kin),
        **{f"kinematic_{k}": v for k, v in foot_skating(feet_pos, fps).items()},
    }
    if foot_force is not None:
        out.update(contact_sliding(feet_pos, foot_force, fps))
    return out


class DanceRecorder:
    """``on_step`` callback of ``MujocoRunner.rollout`` (or ``video.record``) that keeps, per
    control step: tracked-body positions (K, 3), sole sites (2, 3), foot forces (2,)."""

    def __init__(self) -> None:
        self.kept: dict[str, list] = {"body_pos": [], "feet_pos": [], "foot_force": []}

    def __call__(self, runner: Any, _result: Any = None) -> None:
        from ghost_jax.envs.physics import contact_summary

        spec, data = runner.spec, runner.data
        self.kept["body_pos"].append(np.array(data.xpos[spec.tracked_body_ids]))
        self.kept["feet_pos"].append(np.array(data.site_xpos[spec.feet_site_ids]))
        self.kept["foot_force"].append(np.asarray(contact_summary(runner.ids, data)[0],
                                                  np.float64))

    def arrays(self) -> dict[str, np.ndarray]:
        """``body_pos`` (T, K, 3), ``feet_pos`` (T, 2, 3), ``foot_force`` (T, 2)."""
        return {k: np.asarray(v, np.float64) for k, v in self.kept.items()}


def record_dance(runner: Any, clip: int, max_steps: int | None = None,
                 stop_on_done: bool = True) -> dict:
    """Play ``clip`` with a ``MujocoRunner``: its rollout records plus ``DanceRecorder``'s."""
    recorder = DanceRecorder()
    rec = runner.rollout(clip, max_steps, stop_on_done=stop_on_done, on_step=recorder)
    return {**rec, **recorder.arrays()}


def alive_steps(rec: dict) -> int:
    """Steps up to and including the first termination (all of them without one)."""
    term = np.asarray(rec["termination"]) > 0
    return int(term.argmax()) + 1 if term.any() else len(rec["termination"])


__all__ = ["CONTACT_FORCE", "DanceRecorder", "alive_steps", "contact_sliding", "dance_scores",
           "record_dance"]
