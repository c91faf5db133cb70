"""The exo's motor driver at physics rate (`env.drive = "impedance"`), numpy and jnp alike.

Exoskeleton drives close a fast position / impedance loop in their motor drivers while a
slower controller sends setpoints and feedforward (the H2's clinical controller is a force
field around the desired trajectory, Bortole et al. 2015). Here the driver runs every
physics step on the desired trajectory at that instant, and the policy (at the control
rate) moves its setpoint and adds a feedforward torque:

    tau = clip(kp (q_goal(t) + offset - q) + kd (v_goal(t) - v) + tau_ff, +-torque limit)

With `damping = "implicit"` the -kd v term is not computed here but lives in the exo
actuator's velocity bias (`driven_model`), so the implicitfast integrator treats it
implicitly and high gains stay stable; the actuator's force range then clips the total.
While the force is clipped, native MuJoCo leaves that actuator out of the implicit
derivative and MJX (3.17) does not, so the engines disagree whenever the motor saturates;
the default is the explicit law.
Every function takes the array module `xp` (numpy for the native twin, jax.numpy for MJX),
so both engines run one implementation.
"""

from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np

from exojax.policy import action_curve
from exojax.sim.env_config import EnvConfig


def split_action(action: Any, config: EnvConfig, xp: Any) -> tuple[Any, Any]:
    """(setpoint offset rad, feedforward torque N m) per actuated joint from an action in [-1, 1]."""
    d = config.driver
    n = len(config.actuated_sides)
    expo = d.expo_per_action(n)
    e = expo[0] if len(set(expo)) == 1 else np.asarray(expo)  # one e keeps the linear map's shortcut
    a = action_curve(xp.clip(action, -1.0, 1.0), e)
    scale = np.asarray(d.scale_per_action(n))
    if d.action == "offset":
        return scale * a, xp.zeros_like(a)
    if d.action == "torque":
        return xp.zeros_like(a), scale * a
    k = a.shape[-1] // 2
    return scale[:k] * a[..., :k], scale[k:] * a[..., k:]


def joint_gains(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """The driver's kp, kd per actuated joint (hip, knee, ankle tiled over the actuated sides)."""
    n = len(config.actuated_sides)
    return np.tile(config.driver.kp, n).astype(np.float64), np.tile(config.driver.kd, n).astype(np.float64)


def command(q: Any, v: Any, setpoint: Any, v_goal: Any, tau_ff: Any, kp: Any, kd: Any,
            config: EnvConfig, xp: Any) -> Any:
    """The driver's joint torque (N m) before the actuator, for `setpoint` = q_goal + offset: the
    whole law, or without -kd v when implicit."""
    tau = kp * (setpoint - q) + kd * v_goal + tau_ff
    if config.driver.damping == "implicit":
        return tau  # the actuator adds -kd v and clips the sum to its force range
    limit = config.torque_limit
    return xp.clip(tau - kd * v, -limit, limit)


def driven_model(mj_model: mujoco.MjModel, exo_actuators: np.ndarray, config: EnvConfig) -> mujoco.MjModel:
    """The MjModel the env steps: `mj_model` itself, or for the implicit driver a copy whose
    actuated exo motors carry the velocity bias -kd (force = ctrl - kd v, clipped to the force
    range) and no control range (the driver's ctrl may exceed the limit before damping)."""
    if config.drive != "impedance" or config.driver.damping != "implicit":
        return mj_model
    m = copy.deepcopy(mj_model)
    gear = float(config.model.exo_gear)
    _, kd = joint_gains(config)
    limit = config.torque_limit / gear
    for act, k in zip(exo_actuators, kd):
        # joint torque = gear * (ctrl + b * gear * qdot): b = -kd / gear^2 gives -kd qdot
        m.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[act, :3] = (0.0, 0.0, -k / gear**2)
        m.actuator_ctrllimited[act] = 0
        m.actuator_forcerange[act] = (-limit, limit)
    return m


def computed_torque(mjx_model: Any, d: Any, v_idx: Any, a_ref: Any, probe_nm: float) -> Any:
    """Torque on the dofs `v_idx` that makes their acceleration `a_ref` in MJX data `d` (its ctrl
    is what the prediction assumes the other actuators command): qacc(tau) = qacc_0 + A tau on
    those dofs, exact up to contact and limit switching, with A from one forward per probe of
    `probe_nm` N m. jit / vmap-able."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    n = len(v_idx)
    probes = jnp.concatenate([jnp.zeros((1, n)), probe_nm * jnp.eye(n)])  # (n + 1, n) applied torques

    def accel(tau):
        return mjx.forward(mjx_model, d.replace(qfrc_applied=d.qfrc_applied.at[v_idx].set(tau))).qacc[v_idx]

    acc = jax.vmap(accel)(probes)  # (n + 1, n)
    a_mat = ((acc[1:] - acc[0]) / probe_nm).T  # d qacc_i / d tau_j
    return jnp.linalg.solve(a_mat, a_ref - acc[0])
