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

from exojax.sim.env_config import EnvConfig


def split_action(action: Any, config: EnvConfig, xp: Any) -> tuple[Any, Any]:
    """(setpoint offset rad, feedforward torque N m) per actuated joint from an action in [-1, 1]."""
    d = config.driver
    a = xp.clip(action, -1.0, 1.0)
    off_scale, tau_scale = float(np.deg2rad(d.offset_range_deg)), float(d.torque_range)
    if d.action == "offset":
        return off_scale * a, xp.zeros_like(a)
    if d.action == "torque":
        return xp.zeros_like(a), tau_scale * a
    n = a.shape[-1] // 2
    return off_scale * a[..., :n], tau_scale * a[..., n:]


def joint_gains(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """The driver's kp, kd per actuated joint (hip, knee, ankle tiled over the actuated sides)."""
    n = len(config.actuated_sides)
    return np.tile(config.driver.kp, n).astype(np.float64), np.tile(config.driver.kd, n).astype(np.float64)


def command(q: Any, v: Any, q_goal: Any, v_goal: Any, offset: Any, tau_ff: Any, kp: Any, kd: Any,
            config: EnvConfig, xp: Any) -> Any:
    """The driver's joint torque (N m) before the actuator: the whole law, or without -kd v when implicit."""
    tau = kp * (q_goal + offset - q) + kd * v_goal + tau_ff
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
    kd = np.tile(config.driver.kd, len(config.actuated_sides))
    limit = config.torque_limit / gear
    for act, k in zip(exo_actuators, kd):
        # joint torque = gear * (ctrl + b * gear * qdot): b = -kd / gear^2 gives -kd qdot
        m.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[act, :3] = (0.0, 0.0, -k / gear**2)
        m.actuator_ctrllimited[act] = 0
        m.actuator_forcerange[act] = (-limit, limit)
    return m
