"""Replay buffer: ring wrap-around, overwrite order, field alignment, sampling only written rows."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax.agents.ddpg import buffer


def _batch(start: int, n: int, obs_size: int = 3) -> dict:
    ids = jnp.arange(start, start + n, dtype=jnp.float32)
    return {"obs": ids[:, None] * jnp.ones((1, obs_size)), "action": -ids[:, None], "reward": ids * 10,
            "next_obs": ids[:, None] + 0.5 * jnp.ones((1, obs_size)), "terminated": ids % 2,
            "truncated": (ids + 1) % 2}


def test_insert_wraps_and_overwrites_oldest_first():
    buf = buffer.init(10, 3, 1)
    for start in range(0, 16, 4):  # 4 inserts of 4 rows = 16 rows into 10
        buf = buffer.insert(buf, _batch(start, 4))
    assert int(buf.size) == 10 and int(buf.pos) == 16 % 10
    # rows 0..5 hold transitions 10..15 (wrapped), rows 6..9 hold 6..9 (not yet overwritten)
    np.testing.assert_array_equal(np.asarray(buf.data["reward"]) / 10, [10, 11, 12, 13, 14, 15, 6, 7, 8, 9])


def test_fields_stay_aligned_per_row():
    buf = buffer.init(7, 3, 1)
    for start in range(0, 20, 5):
        buf = buffer.insert(buf, _batch(start, 5))
    d = {k: np.asarray(v) for k, v in buf.data.items()}
    ids = d["reward"] / 10
    np.testing.assert_array_equal(d["obs"][:, 0], ids)
    np.testing.assert_array_equal(d["action"][:, 0], -ids)
    np.testing.assert_array_equal(d["next_obs"][:, 2], ids + 0.5)
    np.testing.assert_array_equal(d["terminated"], ids % 2)
    np.testing.assert_array_equal(d["truncated"], (ids + 1) % 2)


def test_sample_only_written_rows_and_aligned():
    buf = buffer.init(100, 3, 1)
    buf = buffer.insert(buf, _batch(1, 5))  # ids 1..5 in rows 0..4; rows 5.. are zero
    s = jax.jit(buffer.sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 2000)
    ids = np.asarray(s["reward"]) / 10
    assert set(np.unique(ids)) == {1, 2, 3, 4, 5}  # never an unwritten row, every row reachable
    np.testing.assert_array_equal(np.asarray(s["obs"])[:, 1], ids)
    np.testing.assert_array_equal(np.asarray(s["action"])[:, 0], -ids)
    counts = np.bincount(ids.astype(int), minlength=6)[1:]
    assert counts.min() > 300  # uniform: 400 expected each


def test_insert_under_jit_with_donation_and_errors():
    buf = buffer.init(8, 3, 1)
    ins = jax.jit(buffer.insert, donate_argnums=0)
    buf = ins(buf, _batch(0, 4))
    buf = ins(buf, _batch(4, 4))
    buf = ins(buf, _batch(8, 4))
    np.testing.assert_array_equal(np.asarray(buf.data["reward"]) / 10, [8, 9, 10, 11, 4, 5, 6, 7])
    with pytest.raises(ValueError, match="capacity"):
        buffer.insert(buffer.init(2, 3, 1), _batch(0, 4))
    with pytest.raises(ValueError, match="fields"):
        buffer.insert(buf, {"obs": jnp.zeros((1, 3))})
