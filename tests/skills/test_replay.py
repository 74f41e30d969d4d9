"""The agent replay ring buffer: fill, keep probability, wrap-around, sampling, errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.skills.replay import ReplayError, init_replay, replay_insert, replay_sample

insert = jax.jit(replay_insert)


def _rows(start: int, n: int) -> jnp.ndarray:
    return jnp.arange(start, start + n, dtype=jnp.float32)[:, None] * jnp.ones((1, 2))


def test_replay__fills_then_wraps_in_order_with_keep_one():
    buf = init_replay(5, 2)
    buf = insert(buf, _rows(0, 3), jax.random.PRNGKey(0), 0.0)  # not full yet: all kept
    buf = insert(buf, _rows(3, 3), jax.random.PRNGKey(1), 0.0)  # fills and keeps all
    np.testing.assert_array_equal(buf.data[:, 0], [5, 1, 2, 3, 4])
    assert int(buf.pointer) == 1 and int(buf.count) == 6
    # full: keep probability 0 stores nothing, 1 overwrites the oldest
    same = insert(buf, _rows(10, 2), jax.random.PRNGKey(2), 0.0)
    np.testing.assert_array_equal(same.data, buf.data)
    assert int(same.count) == 6
    new = insert(buf, _rows(10, 2), jax.random.PRNGKey(2), 1.0)
    np.testing.assert_array_equal(new.data[:, 0], [5, 10, 11, 3, 4])


def test_replay__keep_probability_fraction():
    buf = init_replay(1000, 1)
    buf = insert(buf, jnp.zeros((1000, 1)), jax.random.PRNGKey(0), 0.25)
    buf = insert(buf, jnp.ones((1000, 1)), jax.random.PRNGKey(1), 0.25)
    kept = int(buf.count) - 1000
    assert 200 < kept < 300  # Binomial(1000, 0.25): 250 ± 14
    assert int(jnp.sum(buf.data)) == kept  # the kept ones replaced zeros, contiguously


def test_replay_sample__from_filled_part_or_fallback():
    buf = init_replay(8, 2)
    fallback = -jnp.ones((16, 2))
    np.testing.assert_array_equal(replay_sample(buf, jax.random.PRNGKey(0), 16, fallback),
                                  fallback)
    buf = insert(buf, _rows(1, 3), jax.random.PRNGKey(0), 1.0)
    drawn = replay_sample(buf, jax.random.PRNGKey(1), 16, fallback)
    assert set(np.asarray(drawn[:, 0]).tolist()) == {1.0, 2.0, 3.0}
    with pytest.raises(ReplayError, match="fallback"):
        replay_sample(buf, jax.random.PRNGKey(1), 4, fallback)


def test_replay__bad_sizes_raise():
    with pytest.raises(ReplayError):
        init_replay(0, 2)
    with pytest.raises(ReplayError, match="capacity"):
        replay_insert(init_replay(2, 2), jnp.zeros((3, 2)), jax.random.PRNGKey(0))
    with pytest.raises(ReplayError):
        replay_insert(init_replay(4, 2), jnp.zeros((3, 5)), jax.random.PRNGKey(0))
