"""Sampling model-predictive control on the simulator itself: a measured floor for the driver.

At every control step the controller copies the env's state (the user, their strength and
every physics state included: it knows what the simulator knows), tries `samples` action
sequences over the next `horizon` control steps on the env's own `step`, and applies the
first action of the sequence with the highest summed reward (the training reward). Sequence 0
is the nominal itself (zero action = the driver alone, or an exported policy's action at every
planned step), so the chosen plan is never worse than the nominal over the horizon. The other
sequences add Gaussian perturbations (sigma, in action units) held over `knots` equal pieces
of the horizon: slow perturbations, because the useful change here is to act earlier.

It is an evaluation controller (far too slow to deploy): each control step costs
samples x horizon env steps. It answers whether any controller with the simulator's own model
can beat the driver on every joint, which the one-step `oracle` cannot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import jax
import jax.numpy as jnp

from exojax.config import ConfigError

MPC_KEY = 0x6D7063  # folded into the episode's key: the plans' draws, apart from the env's own
# Envs stepped at once per compiled call (episodes x samples). On the 2-core CPU a 112-episode batch
# of the default planner (3,584 envs) stalled after its compile (every thread idle in a futex wait,
# on 1 or 2 XLA devices, with or without multithreaded Eigen); 40-episode batches (1,280 envs) ran.
# `exojax.eval.run.evaluate` caps its batch at `Settings.batch_episodes` for `mpc`.
BATCH_ENVS = 1280


@dataclass(frozen=True)
class Settings:
    """The planner: `samples` sequences over `horizon` control steps, perturbations held over `knots` pieces."""

    horizon: int = 16
    samples: int = 32
    knots: int = 4
    sigma: float = 0.5

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ConfigError(f"mpc horizon = {self.horizon}: must be at least 1 control step")
        if self.samples < 1:
            raise ConfigError(f"mpc samples = {self.samples}: must be at least 1 (sequence 0 is the nominal)")
        if self.knots < 1 or self.horizon % self.knots:
            raise ConfigError(f"mpc knots = {self.knots}: must be >= 1 and divide the horizon ({self.horizon})")
        if not self.sigma >= 0.0:
            raise ConfigError(f"mpc sigma = {self.sigma}: must be >= 0")

    @property
    def batch_episodes(self) -> int:
        """Episodes per compiled call: `BATCH_ENVS` envs at most (40 for the default 32 samples)."""
        return max(1, BATCH_ENVS // self.samples)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain values (for settings.json and tables)."""
        return asdict(self)


def make_fn(env, nominal_fn: Callable[[Any, jax.Array], jax.Array], settings: Settings) -> Callable:
    """`fn(params, obs, state) -> action`; `nominal_fn(params["nominal"], obs) -> action` is the plans' base."""
    horizon, samples, knots, sigma = settings.horizon, settings.samples, settings.knots, settings.sigma
    n_act = env.action_size
    repeat = horizon // knots

    def plan_cost(params, state, eps):
        """Summed reward of one plan: the nominal plus `eps` (horizon, actions) from `state`."""

        def body(carry, e):
            s, alive, total = carry
            a = jnp.clip(nominal_fn(params["nominal"], s.obs) + e, -1.0, 1.0)
            s1 = env.step(s, a)
            total = total + alive * s1.reward
            return (s1, alive * (1.0 - s1.done), total), None

        (_, _, total), _ = jax.lax.scan(body, (state, jnp.ones(()), jnp.zeros(())), eps)
        return total

    def fn(params, obs, state):
        key = jax.random.fold_in(jax.random.fold_in(state.info["rng"], MPC_KEY), state.info["step"])
        pieces = sigma * jax.random.normal(key, (samples, knots, n_act))
        pieces = pieces.at[0].set(0.0)  # sequence 0: the nominal alone
        eps = jnp.repeat(pieces, repeat, axis=1)  # (samples, horizon, actions)
        totals = jax.vmap(plan_cost, in_axes=(None, None, 0))(params, state, eps)
        totals = jnp.where(jnp.isfinite(totals), totals, -jnp.inf)
        best = jnp.argmax(totals)
        return jnp.clip(nominal_fn(params["nominal"], obs) + eps[best, 0], -1.0, 1.0)

    return fn
