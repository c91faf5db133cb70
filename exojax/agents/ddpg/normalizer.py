"""Running observation mean / variance (parallel Welford merge, Chan et al. 1979).

Updated once per training iteration with that iteration's observations from every device
(merged with psum), then frozen while the iteration's gradient updates run. The same
normalisation feeds actor and critic and is written into exported policies.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

STD_MIN = 1e-6  # floor of the std (a constant observation would otherwise divide by 0)


@struct.dataclass
class RunningStats:
    """count (float), mean and sum of squared deviations M2 per observation entry."""

    count: jax.Array
    mean: jax.Array
    m2: jax.Array


def init(obs_size: int) -> RunningStats:
    """No observations seen: mean 0, std 1."""
    return RunningStats(count=jnp.zeros((), jnp.float32), mean=jnp.zeros((obs_size,), jnp.float32),
                        m2=jnp.zeros((obs_size,), jnp.float32))


def update(stats: RunningStats, batch: jax.Array, axis_name: str | None = None) -> RunningStats:
    """Merge a batch (rows = observations) into the stats; over all devices of `axis_name`."""
    n = jnp.asarray(batch.shape[0], jnp.float32)
    total = jnp.sum(batch, axis=0)
    if axis_name is not None:
        n = jax.lax.psum(n, axis_name)
        total = jax.lax.psum(total, axis_name)
    mean_b = total / n
    m2_b = jnp.sum(jnp.square(batch - mean_b), axis=0)
    if axis_name is not None:
        m2_b = jax.lax.psum(m2_b, axis_name)
    count = stats.count + n
    delta = mean_b - stats.mean
    mean = stats.mean + delta * (n / count)
    m2 = stats.m2 + m2_b + jnp.square(delta) * (stats.count * n / count)
    return RunningStats(count=count, mean=mean, m2=m2)


def std(stats: RunningStats) -> jax.Array:
    """Population std (1 before any observation)."""
    var = jnp.where(stats.count > 0, stats.m2 / jnp.maximum(stats.count, 1.0), 1.0)
    return jnp.maximum(jnp.sqrt(var), STD_MIN)


def normalize(stats: RunningStats | None, obs: jax.Array, clip: float) -> jax.Array:
    """(obs - mean) / std clipped to [-clip, clip]; identity when `stats` is None."""
    if stats is None:
        return obs
    return jnp.clip((obs - stats.mean) / std(stats), -clip, clip)
