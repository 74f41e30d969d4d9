"""``TrackingConfig``'s proprio buffer: its default, validation and ``with_buffer`` (no env is
built; the buffer in a running env is tested with the student in tests/student/test_dagger.py)."""

from __future__ import annotations

import dataclasses

import pytest

from ghost_jax.envs import observations as O
from ghost_jax.envs.config import TrackingConfig


def test_buffer_defaults_to_history_and_is_validated():
    assert TrackingConfig().buffer_frames == 1
    assert TrackingConfig(history=4).buffer_frames == 4
    assert TrackingConfig(history=2, proprio_buffer=15).buffer_frames == 15
    assert TrackingConfig(history=3, proprio_buffer=3).buffer_frames == 3
    with pytest.raises(ValueError, match="proprio_buffer 2 < history 3"):
        TrackingConfig(history=3, proprio_buffer=2)
    with pytest.raises(ValueError, match="proprio_buffer"):
        dataclasses.replace(TrackingConfig(proprio_buffer=4), history=5)


def test_with_buffer_grows_the_buffer_only():
    teacher = TrackingConfig(history=3)
    student = teacher.with_buffer(15)
    assert student.proprio_buffer == 15 and student.history == 3
    assert O.actor_spec(student, 29) == O.actor_spec(teacher, 29)  # the actor is unchanged
    assert teacher.with_buffer(2) is teacher and teacher.with_buffer(3) is teacher
    assert student.with_buffer(5) is student
