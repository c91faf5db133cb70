"""The paper's tracking reward (Rose et al. 2021), as one pure function.

For the tracked joints j (hip, knee, ankle of each actuated leg), with angles in radians:

    r = sum_j w_j * ( w_F * F(q_j) + w_G * G(q_j) )
    F(q) = -|q - q_desired|
    G(q) = -ramp(q - q_max) - ramp(q_min - q),   ramp(y) = max(y, 0)

q_min / q_max are the minimum / maximum of the (scaled) desired pattern over its cycle,
widened by a band (20 degrees in the paper). Defaults: w_F = 5, w_G = 1, w_j = 1. There is
no energy term. Inside the band G is 0, so the reward is 5 x the negative summed error.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RewardWeights:
    """Weights of the paper's reward; `band` in radians (20 deg by default)."""

    w_tracking: float = 5.0
    w_band: float = 1.0
    joint_weights: tuple[float, ...] = (1.0, 1.0, 1.0)
    band: float = math.radians(20.0)


def tracking_reward(
    q: jnp.ndarray,
    q_desired: jnp.ndarray,
    pattern_min: jnp.ndarray,
    pattern_max: jnp.ndarray,
    weights: RewardWeights,
) -> tuple[jnp.ndarray, dict[str, jnp.ndarray]]:
    """Reward of one step and its two parts (tracking F, band G), each already weighted.

    All angle arguments have the same shape (..., n_joints) in radians; `pattern_min` and
    `pattern_max` are the desired pattern's extremes (before widening by the band).
    """
    jw = jnp.asarray(weights.joint_weights, dtype=q.dtype)
    f = -jnp.abs(q - q_desired)
    q_max = pattern_max + weights.band
    q_min = pattern_min - weights.band
    g = -jnp.maximum(q - q_max, 0.0) - jnp.maximum(q_min - q, 0.0)
    tracking = weights.w_tracking * jnp.sum(jw * f, axis=-1)
    band = weights.w_band * jnp.sum(jw * g, axis=-1)
    return tracking + band, {"reward_tracking": tracking, "reward_band": band}
