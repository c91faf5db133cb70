"""The desired trajectory with its derivatives, for model-based baselines (jit/vmap-able).

`exojax.gait.lookup` gives angle and velocity; computed-torque control also needs the
desired acceleration. It is the second derivative of the same periodic cubic spline
(C2, so continuous across heel strike): d2q/dt2 = (d2q/du2) * (100 / stride_time)^2, u the
position in percent of the cycle.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax import gait
from exojax.gait.table import N_SEGMENTS, GaitTable


def lookup_acceleration(table: GaitTable, index: jax.Array, phase: jax.Array) -> jax.Array:
    """Desired angular acceleration (3,) rad/s^2 of pattern `index` at `phase` (cycles, periodic)."""
    u = jnp.mod(phase, 1.0) * N_SEGMENTS
    k = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, N_SEGMENTS - 1)
    t = (u - k.astype(u.dtype))[..., None]
    c = table.coef[index, k]  # (4, 3): q = c0 + c1 t + c2 t^2 + c3 t^3
    d2q_dt2 = 2.0 * c[2] + 6.0 * c[3] * t
    return d2q_dt2 * (N_SEGMENTS / table.stride_time[index]) ** 2


def desired_state(table: GaitTable, index: jax.Array, scale: jax.Array, phase: jax.Array):
    """Scaled desired angle, velocity and acceleration (each (3,), SI) at `phase`."""
    q, qd = gait.lookup(table, index, phase)
    qdd = lookup_acceleration(table, index, phase)
    return gait.scale(q, scale), gait.scale(qd, scale), gait.scale(qdd, scale)
