"""Tiny brax-interface probe envs with known answers, for checking a learner.

- `ProbeEnv("constant")`: obs 0, reward 1, episodes of `horizon` steps ended by time limit
  (truncation, so the learner must bootstrap): Q = 1 / (1 - gamma) everywhere.
- `ProbeEnv("terminal")`: obs 0, reward 1, every step terminates: Q = 1 (no bootstrap).
- `ProbeEnv("obs_reward")`: obs uniform in [-1, 1], reward = obs[0], terminates each step:
  Q(s, a) = s[0].
- `ProbeEnv("action_reward")`: obs uniform in [-1, 1]^2, reward = -(a - 0.5 obs[0])^2,
  terminates each step: optimal action 0.5 obs[0], Q(s, a) = -(a - 0.5 s[0])^2.
Optional per-env episode lengths (`horizon` drawn in [horizon_min, horizon]) exercise the
AutoResetWrapper. metrics: {"obs0": obs[0]}; info: {"rng", "steps", "horizon", "truncation"}.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

KINDS = ("constant", "terminal", "obs_reward", "action_reward")


class ProbeEnv(Env):
    """A one-number-answer env (see module docstring)."""

    def __init__(self, kind: str, horizon: int = 10, horizon_min: int | None = None) -> None:
        if kind not in KINDS:
            raise ValueError(f"probe kind {kind!r} unknown; known: {', '.join(KINDS)}")
        self.kind = kind
        self.horizon = horizon
        self.horizon_min = horizon if horizon_min is None else horizon_min
        self._obs_size = 2 if kind == "action_reward" else 1

    def _obs(self, key: jax.Array) -> jax.Array:
        if self.kind in ("constant", "terminal"):
            return jnp.zeros((self._obs_size,))
        return jax.random.uniform(key, (self._obs_size,), minval=-1.0, maxval=1.0)

    def reset(self, rng: jax.Array) -> State:
        """First observation; draws this episode's length."""
        k_obs, k_len, k_next = jax.random.split(rng, 3)
        obs = self._obs(k_obs)
        horizon = jax.random.randint(k_len, (), self.horizon_min, self.horizon + 1).astype(jnp.float32)
        zero = jnp.zeros(())
        info = {"rng": k_next, "steps": zero, "horizon": horizon, "truncation": zero}
        return State(pipeline_state=None, obs=obs, reward=zero, done=zero, metrics={"obs0": obs[0]}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        """Reward of (obs, action); next obs; done by termination or time limit."""
        k_obs, k_next = jax.random.split(state.info["rng"])
        obs, a = state.obs, action[0]
        if self.kind in ("constant", "terminal"):
            reward = jnp.ones(())
        elif self.kind == "obs_reward":
            reward = obs[0]
        else:
            reward = -jnp.square(a - 0.5 * obs[0])
        steps = state.info["steps"] + 1
        terminated = jnp.ones(()) if self.kind != "constant" else jnp.zeros(())
        truncation = jnp.where((steps >= state.info["horizon"]) & (terminated == 0), 1.0, 0.0)
        done = jnp.maximum(terminated, truncation)
        nobs = self._obs(k_obs)
        info = {**state.info, "rng": k_next, "steps": steps, "truncation": truncation}
        return state.replace(obs=nobs, reward=reward, done=done, metrics={"obs0": nobs[0]}, info=info)

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "probe"
