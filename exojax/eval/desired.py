"""The desired trajectory with its derivatives, for model-based baselines (jit/vmap-able).

`exojax.gait.lookup` gives angle and velocity; computed-torque control also needs the
desired acceleration (`exojax.gait.table.lookup_acceleration`). It is the second derivative
of the same periodic cubic spline (C2, so continuous across heel strike):
d2q/dt2 = (d2q/du2) * (100 / stride_time)^2, u the position in percent of the cycle.
"""

from __future__ import annotations

import jax

from exojax import gait
from exojax.gait.table import GaitTable, lookup_acceleration


def desired_state(table: GaitTable, index: jax.Array, scale: jax.Array, phase: jax.Array):
    """Scaled desired angle, velocity and acceleration (each (3,), SI) at `phase`."""
    q, qd = gait.lookup(table, index, phase)
    qdd = lookup_acceleration(table, index, phase)
    return gait.scale(q, scale), gait.scale(qd, scale), gait.scale(qdd, scale)
