"""A pattern set on device: periodic cubic splines of every pattern, cheap to look up in jit.

Interpolation. Each joint of each pattern is a periodic cubic spline (C2: angle, velocity and
acceleration are continuous, also across heel strike) through the samples at 0, 1, ..., 99 %.
Sample 100 is heel strike again; on disk it may differ from sample 0 by the stride-to-stride
drift of an averaged cycle. That seam gap g = x[100] - x[0] is removed as a linear drift before
fitting, y[k] = x[k] - g * k / 100, so y[100] == y[0] and the spline closes without a kink or a
jump. For a closed curve (g = 0, e.g. all baseline patterns) the spline passes exactly through
all 101 samples; otherwise through the drift-corrected samples (a shift of at most |g| deg,
|g| <= 10 deg is enforced on load and is < 1 deg for most shipped patterns).

Coefficients are computed once on the host (scipy) and stored per segment, so `lookup` is one
gather and a Horner evaluation: it runs inside every env step of thousands of envs.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from scipy.interpolate import CubicSpline

from exojax.gait.pattern import N_SAMPLES, Pattern

N_SEGMENTS = N_SAMPLES - 1  # 100 spline segments of 1 % each
_DENSE = 2000  # points per cycle for q_min / q_max of the interpolant


def closed_samples_deg(angles_deg: np.ndarray) -> np.ndarray:
    """Remove the seam gap as a linear drift: (101, 3) -> (101, 3) with row 100 == row 0."""
    a = np.asarray(angles_deg, dtype=np.float64)
    gap = a[-1] - a[0]
    return a - gap[None, :] * (np.arange(N_SAMPLES, dtype=np.float64)[:, None] / N_SEGMENTS)


def spline_coefficients(angles_deg: np.ndarray) -> np.ndarray:
    """Periodic cubic spline coefficients in radians, (100, 4, 3): q = c0 + c1 t + c2 t^2 + c3 t^3.

    t in [0, 1) is the position inside a 1 % segment.
    """
    y = np.deg2rad(closed_samples_deg(angles_deg))
    y[-1] = y[0]  # exact equality for scipy's periodic check after float round-off
    x = np.arange(N_SAMPLES, dtype=np.float64)  # knots in percent: segment width 1
    cs = CubicSpline(x, y, axis=0, bc_type="periodic")
    # scipy: c[m, k, j] multiplies (x - x_k)^(3 - m); reorder to ascending powers.
    return np.transpose(cs.c[::-1], (1, 0, 2))


@struct.dataclass
class GaitTable:
    """All patterns of one set as device arrays (radians): spline coefficients and helpers."""

    coef: jax.Array  # (P, 100, 4, 3) periodic cubic spline coefficients, rad per segment
    stride_time: jax.Array  # (P,) seconds
    q_min: jax.Array  # (P, 3) minimum of each joint over the cycle (interpolant), rad
    q_max: jax.Array  # (P, 3) maximum of each joint over the cycle (interpolant), rad
    speed_class_id: jax.Array  # (P,) int32 index into `speed_class_names`
    names: tuple[str, ...] = struct.field(pytree_node=False, default=())
    speed_class_names: tuple[str, ...] = struct.field(pytree_node=False, default=())

    @property
    def n_patterns(self) -> int:
        """Number of patterns P."""
        return int(self.stride_time.shape[0])

    @classmethod
    def from_set(cls, pattern_set: Sequence[Pattern], dtype=jnp.float32) -> GaitTable:
        """Build the table from a PatternSet (or any sequence of Pattern)."""
        patterns = list(pattern_set)
        if not patterns:
            raise ValueError("GaitTable.from_set: the pattern set is empty")
        coef = np.stack([spline_coefficients(p.angles_deg) for p in patterns])
        dense = _evaluate_np(coef, np.linspace(0.0, 1.0, _DENSE, endpoint=False))  # (P, D, 3)
        class_names = tuple(dict.fromkeys(p.speed_class for p in patterns))
        return cls(
            coef=jnp.asarray(coef, dtype=dtype),
            stride_time=jnp.asarray([p.stride_time_s for p in patterns], dtype=dtype),
            q_min=jnp.asarray(dense.min(axis=1), dtype=dtype),
            q_max=jnp.asarray(dense.max(axis=1), dtype=dtype),
            speed_class_id=jnp.asarray([class_names.index(p.speed_class) for p in patterns], dtype=jnp.int32),
            names=tuple(p.name for p in patterns),
            speed_class_names=class_names,
        )


def lookup(table: GaitTable, index: jax.Array, phase: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Desired angles q (3,) rad and velocities qdot (3,) rad/s of pattern `index` at `phase`.

    `phase` is in gait cycles and periodic (any real; 0 = heel strike). jit- and vmap-able.
    qdot = (dq/dphase) / stride_time.
    """
    u = jnp.mod(phase, 1.0) * N_SEGMENTS
    k = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, N_SEGMENTS - 1)  # mod can return 1.0 in float
    t = (u - k.astype(u.dtype))[..., None]
    c = table.coef[index, k]  # (4, 3)
    q = c[0] + t * (c[1] + t * (c[2] + t * c[3]))
    dq_dt = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3]))
    qdot = dq_dt * (N_SEGMENTS / table.stride_time[index])
    return q, qdot


def lookup_acceleration(table: GaitTable, index: jax.Array, phase: jax.Array) -> jax.Array:
    """Desired angular acceleration (3,) rad/s^2 of pattern `index` at `phase`: the spline's second derivative."""
    u = jnp.mod(phase, 1.0) * N_SEGMENTS
    k = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, N_SEGMENTS - 1)
    t = (u - k.astype(u.dtype))[..., None]
    c = table.coef[index, k]  # (4, 3): q = c0 + c1 t + c2 t^2 + c3 t^3
    d2q_dt2 = 2.0 * c[2] + 6.0 * c[3] * t
    return d2q_dt2 * (N_SEGMENTS / table.stride_time[index]) ** 2


def scale(q: jax.Array, s: jax.Array) -> jax.Array:
    """Scaled pattern q_s = s * q (neutral standing = 0); apply the same to qdot."""
    return s * q


def _evaluate_np(coef: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Host-side evaluation of (P, 100, 4, 3) coefficients at phases (D,) -> (P, D, 3)."""
    u = np.mod(phase, 1.0) * N_SEGMENTS
    k = np.clip(np.floor(u).astype(int), 0, N_SEGMENTS - 1)
    t = (u - k)[None, :, None]
    c = coef[:, k]  # (P, D, 4, 3)
    return c[:, :, 0] + t * (c[:, :, 1] + t * (c[:, :, 2] + t * c[:, :, 3]))
