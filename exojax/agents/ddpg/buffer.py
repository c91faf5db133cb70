"""Device-resident replay buffer: a pytree of per-field ring arrays.

Fields: obs, action, reward, next_obs, terminated, truncated (and discount, gamma^k, for
n-step transitions: `init(..., discount=True)`). `insert` writes a whole batch
of env transitions at the ring position (wrapping around, oldest rows overwritten first);
`sample` draws rows uniformly with replacement from the rows written so far. Position and
size are device scalars, so everything runs inside jit; the trainer donates the state that
holds the buffer, so XLA updates it in place instead of copying it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated")


@struct.dataclass
class Buffer:
    """Ring buffer: `data[field]` has shape (capacity, ...); `pos` next row; `size` rows written."""

    data: dict[str, jax.Array]
    pos: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        """Rows the buffer holds (static)."""
        return self.data["reward"].shape[0]


def init(capacity: int, obs_size: int, action_size: int, *, discount: bool = False) -> Buffer:
    """An empty buffer of `capacity` rows (with a per-row `discount` field for n-step transitions)."""
    if capacity < 1:
        raise ValueError(f"buffer capacity must be >= 1, got {capacity}")
    f = jnp.float32
    data = {
        "obs": jnp.zeros((capacity, obs_size), f),
        "action": jnp.zeros((capacity, action_size), f),
        "reward": jnp.zeros((capacity,), f),
        "next_obs": jnp.zeros((capacity, obs_size), f),
        "terminated": jnp.zeros((capacity,), f),
        "truncated": jnp.zeros((capacity,), f),
    }
    if discount:
        data["discount"] = jnp.zeros((capacity,), f)
    return Buffer(data=data, pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def insert(buf: Buffer, batch: dict[str, jax.Array]) -> Buffer:
    """Write `n` rows (leading axis of every field) at the ring position; n <= capacity."""
    if set(batch) != set(buf.data):
        raise ValueError(f"buffer insert needs fields {tuple(buf.data)}, got {sorted(batch)}")
    n = batch["reward"].shape[0]
    cap = buf.capacity
    if n > cap:
        raise ValueError(f"cannot insert {n} rows into a buffer of capacity {cap}")
    idx = (buf.pos + jnp.arange(n, dtype=jnp.int32)) % cap
    data = {k: buf.data[k].at[idx].set(batch[k].astype(buf.data[k].dtype), unique_indices=True) for k in buf.data}
    return Buffer(data=data, pos=(buf.pos + n) % cap, size=jnp.minimum(buf.size + n, cap))


def sample(buf: Buffer, key: jax.Array, batch_size: int) -> dict[str, jax.Array]:
    """`batch_size` rows drawn uniformly with replacement from [0, size) (size must be >= 1)."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return {k: v[idx] for k, v in buf.data.items()}
