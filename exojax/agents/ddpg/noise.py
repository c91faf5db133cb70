"""Exploration noise: Gaussian (paper, sigma 0.3) or Ornstein-Uhlenbeck, then clip to [-1, 1].

The OU state is one vector per env, kept in the train state and reset to zero when that
env's episode ends.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gaussian(key: jax.Array, action: jax.Array, sigma: jax.Array) -> jax.Array:
    """action + N(0, sigma^2), clipped to [-1, 1]."""
    return jnp.clip(action + sigma * jax.random.normal(key, action.shape), -1.0, 1.0)


def ou_step(key: jax.Array, x: jax.Array, sigma: jax.Array, theta: float, dt: float) -> jax.Array:
    """One Euler-Maruyama step of dx = -theta x dt + sigma sqrt(dt) dW (mean 0)."""
    return x - theta * x * dt + sigma * jnp.sqrt(dt) * jax.random.normal(key, x.shape)


def ou_reset(x: jax.Array, done: jax.Array) -> jax.Array:
    """Zero the OU state of envs whose episode ended (`done` per env)."""
    return jnp.where(done[:, None] > 0, 0.0, x)
