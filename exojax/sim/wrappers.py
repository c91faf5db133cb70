"""Wrappers of the exo env: `ResidualPDWrapper` puts a PD prior under the agent's action (`env.residual`).

The training wrapper, `AutoResetWrapper`, is generic and lives with the learner
(`exojax.agents.wrappers`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper

from exojax.policy import apply_prior, prior_arrays
from exojax.sim.observation import feature_indices


def residual_prior(env: Env, residual: Any) -> dict[str, Any]:
    """The PD prior of a residual policy on the exo env, as the export manifest stores it.

    `residual` is an `EnvConfig.residual`; gains are tiled over the actuated sides, indices
    point at each actuated joint's `error` and `velocity` observation entries.
    """
    sides = env.config.actuated_sides
    # One number when every joint has the same authority (the manifest of such a policy
    # reads as before per-joint scales existed); per action otherwise.
    scale = float(residual.scale) if not residual.joint_scale else [float(x) for x in residual.scales] * len(sides)
    return {
        "type": "pd",
        "kp": [float(g) for g in residual.kp] * len(sides),
        "kd": [float(g) for g in residual.kd] * len(sides),
        "error_index": feature_indices(env.observation_layout, sides, "error"),
        "velocity_index": feature_indices(env.observation_layout, sides, "velocity"),
        "torque_limit_nm": float(env.config.torque_limit),
        "residual_scale": scale,
    }


class ResidualPDWrapper(Wrapper):
    """The agent's action is a residual on a PD prior: the env receives clip(pd(obs) + scale * a, -1, 1).

    The PD term reads the observation the action was chosen on (`state.obs`), so the law is
    a function of the observation alone and the exported policy reproduces it exactly
    (`exojax.policy.apply_prior`; `prior` is `residual_prior`'s dict).
    """

    def __init__(self, env: Env, prior: dict[str, Any]):
        super().__init__(env)
        self._arrays = prior_arrays(prior, jnp, jnp.float32)

    def step(self, state: State, action: jax.Array) -> State:
        """Step the env with the total command of `action` on the prior."""
        return self.env.step(state, apply_prior(self._arrays, state.obs, action, jnp))
