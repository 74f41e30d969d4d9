"""Reward terms, relative targets and metrics against hand-computed values (no physics)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.envs.config import RewardParams, TerminationParams
from ghost_jax.envs.physics import RobotKinematics
from ghost_jax.envs.rewards import (
    joint_limit_cost,
    penalty_terms,
    relative_reference,
    termination_causes,
    tracking_errors,
    tracking_reward_terms,
)
from ghost_jax.eval.metrics import episode_success, step_metrics
from ghost_jax.motion.library import MotionFrame

K, J, ANCHOR = 3, 4, 1
IDENTITY = jnp.array([1.0, 0.0, 0.0, 0.0])


def yaw(angle: float) -> jnp.ndarray:
    return jnp.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def make_pair():
    """A robot and a reference that agree exactly: bodies on a line, identity orientations."""
    body_pos = jnp.array([[0.0, 0.0, 0.8], [0.0, 0.0, 1.1], [0.2, 0.1, 0.1]])
    quat = jnp.tile(IDENTITY, (K, 1))
    zeros3 = jnp.zeros((K, 3))
    robot = RobotKinematics(
        root_pos=body_pos[0], root_quat=IDENTITY, root_lin_vel=jnp.zeros(3),
        root_ang_vel_local=jnp.zeros(3), joint_pos=jnp.zeros(J), joint_vel=jnp.zeros(J),
        body_pos=body_pos, body_quat=quat, body_lin_vel=zeros3, body_ang_vel=zeros3,
    )
    ref = MotionFrame(
        root_pos=body_pos[0], root_quat=IDENTITY, root_lin_vel=jnp.zeros(3),
        root_ang_vel=jnp.zeros(3), joint_pos=jnp.zeros(J), joint_vel=jnp.zeros(J),
        body_pos=body_pos, body_quat=quat, body_lin_vel=zeros3, body_ang_vel=zeros3,
    )
    return robot, ref


def rewards(robot, ref, p=RewardParams()):
    rel = relative_reference(robot, ref, ANCHOR)
    err = tracking_errors(robot, ref, rel, ANCHOR)
    return err, tracking_reward_terms(err, p)


def test_perfect_tracking_gives_every_weight():
    robot, ref = make_pair()
    err, terms = rewards(robot, ref)
    p = RewardParams()
    assert float(err.body_pos) == pytest.approx(0.0, abs=1e-12)
    assert float(terms["anchor_pos"]) == pytest.approx(p.anchor_pos_weight)
    assert float(terms["body_pos"]) == pytest.approx(p.body_pos_weight)
    assert float(terms["joint_pos"]) == pytest.approx(p.joint_pos_weight)
    assert float(sum(terms.values())) == pytest.approx(5.5, rel=1e-6)


def test_reference_shifted_in_xy_costs_only_the_anchor_term():
    robot, ref = make_pair()
    ref = ref.replace(body_pos=ref.body_pos + jnp.array([0.3, 0.0, 0.0]))
    err, terms = rewards(robot, ref)
    # Anchor error is global: 0.3² = 0.09 m², σ = 0.3 -> 0.5·exp(-1).
    assert float(err.anchor_pos) == pytest.approx(0.09, rel=1e-6)
    assert float(terms["anchor_pos"]) == pytest.approx(0.5 * math.exp(-1.0), rel=1e-5)
    # Relative targets are moved to the robot anchor's x, y: no body error at all.
    assert float(err.body_pos) == pytest.approx(0.0, abs=1e-10)


@pytest.mark.parametrize(("shift", "fires"), [(0.45, False), (0.55, True)])
def test_body_position_termination_at_half_a_metre_of_drift(shift, fires):
    robot, ref = make_pair()
    ref = ref.replace(body_pos=ref.body_pos + jnp.array([shift, 0.0, 0.0]))
    ids = SimpleNamespace(anchor_index=ANCHOR, end_effector_index=jnp.array([2]))
    causes = np.asarray(termination_causes(robot, ref, ids, TerminationParams()))
    # Mean world-frame body error = the shift; heights and orientations agree exactly.
    assert causes.tolist() == [False, False, False, fires]


def test_reference_height_offset_is_kept_in_relative_targets():
    robot, ref = make_pair()
    ref = ref.replace(body_pos=ref.body_pos + jnp.array([0.0, 0.0, 0.1]))
    err, _ = rewards(robot, ref)
    # z comes from the reference, so every body is 0.1 m off: mean squared error 0.01.
    assert float(err.body_pos) == pytest.approx(0.01, rel=1e-5)


def test_reference_yawed_about_anchor_costs_orientation_not_shape():
    robot, ref = make_pair()
    q = yaw(math.pi / 2)
    anchor = ref.body_pos[ANCHOR]
    rotated = jnp.stack([anchor + _rot_z(p - anchor, math.pi / 2) for p in ref.body_pos])
    ref = ref.replace(body_pos=rotated, body_quat=jnp.tile(q, (K, 1)))
    err, terms = rewards(robot, ref)
    assert float(err.anchor_ori) == pytest.approx((math.pi / 2) ** 2, rel=1e-5)
    assert float(terms["anchor_ori"]) == pytest.approx(
        0.5 * math.exp(-((math.pi / 2) ** 2) / 0.16), rel=1e-4
    )
    assert float(err.body_pos) == pytest.approx(0.0, abs=1e-10)
    assert float(err.body_ori) == pytest.approx(0.0, abs=1e-6)


def _rot_z(v, angle):
    c, s = math.cos(angle), math.sin(angle)
    return jnp.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def test_velocity_and_joint_errors():
    robot, ref = make_pair()
    ref = ref.replace(
        body_lin_vel=ref.body_lin_vel.at[0].set(jnp.array([3.0, 0.0, 0.0])),
        joint_pos=jnp.array([0.2, 0.0, 0.0, 0.0]),
    )
    err, terms = rewards(robot, ref)
    assert float(err.body_lin_vel) == pytest.approx(9.0 / K, rel=1e-6)  # mean over bodies
    assert float(err.joint_pos) == pytest.approx(0.04 / J, rel=1e-6)  # mean over joints
    assert float(terms["body_lin_vel"]) == pytest.approx(math.exp(-3.0), rel=1e-5)


def test_penalties_by_hand():
    joint_range = jnp.array([[-1.0, 1.0]] * J)
    # Soft range with fraction 0.9 is [-0.9, 0.9]: 0.95 is 0.05 over, -1.0 is 0.1 under.
    q = jnp.array([0.95, -1.0, 0.0, 0.5])
    assert float(joint_limit_cost(q, joint_range, 0.9)) == pytest.approx(0.15, rel=1e-5)
    a, a_prev = jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.array([0.0, 0.0, 2.0, 0.0])
    terms = penalty_terms(a, a_prev, q, joint_range, jnp.float32(2.0), RewardParams())
    assert float(terms["action_rate"]) == pytest.approx(-0.1 * 5.0)
    assert float(terms["joint_limit"]) == pytest.approx(-10.0 * 0.15, rel=1e-5)
    assert float(terms["undesired_contacts"]) == pytest.approx(-0.2)


def test_step_metrics_by_hand():
    robot, ref = make_pair()
    ref = ref.replace(
        joint_pos=jnp.array([0.1, -0.3, 0.0, 0.0]),
        body_pos=ref.body_pos.at[2].add(jnp.array([0.0, 0.3, 0.4])),  # one body 0.5 m off
        body_lin_vel=ref.body_lin_vel.at[1].set(jnp.array([0.0, 0.6, 0.0])),
    )
    m = step_metrics(robot, ref, ANCHOR)
    assert float(m["error/mpjpe"]) == pytest.approx(0.1, rel=1e-6)  # (0.1 + 0.3) / 4
    assert float(m["error/mpkpe"]) == pytest.approx(0.5 / 3, rel=1e-6)
    assert float(m["error/mpkpe_local"]) == pytest.approx(0.5 / 3, rel=1e-6)  # root unchanged
    assert float(m["error/vel"]) == pytest.approx(0.2, rel=1e-6)
    # Shifting the whole reference leaves the root-relative error unchanged.
    shifted = ref.replace(body_pos=ref.body_pos + 1.0, root_pos=ref.root_pos + 1.0)
    m2 = step_metrics(robot, shifted, ANCHOR)
    assert float(m2["error/mpkpe_local"]) == pytest.approx(0.5 / 3, rel=1e-5)


def test_episode_success_rule():
    ok = np.full(10, 0.1)
    assert episode_success(ok, np.zeros(10, bool), reached_end=True)
    assert not episode_success(ok, np.zeros(10, bool), reached_end=False)
    assert not episode_success(np.r_[ok[:9], 0.6], np.zeros(10, bool), reached_end=True)
    term = np.zeros(10, bool)
    term[3] = True
    assert not episode_success(ok, term, reached_end=True)
