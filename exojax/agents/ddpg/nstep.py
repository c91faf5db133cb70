"""n-step transitions built on insertion from a per-env window of the last n - 1 env steps.

Each iteration the window plus the new step is n consecutive steps of every env, oldest first;
the n-step transition starting at the oldest step goes to the replay buffer and the window
moves on by one. So every step starts exactly one transition, inserted n - 1 iterations late
(the first n - 1 iterations insert nothing). The transition is cut at the first episode end
in the window (with auto-reset envs the steps after it belong to the next episode):

    k = 1 + index of the first done step (n when none), R = sum_{j<k} gamma^j r_j,
    next_obs, terminated, truncated of step k - 1, discount = gamma^k,

so a time limit inside the window bootstraps from the final observation of the episode
(gamma^k Q'(s_final)) and a termination does not bootstrap at all.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated", "done")


def init(n_step: int, num_envs: int, obs_size: int, action_size: int) -> dict[str, jax.Array]:
    """An empty window: every field (n_step - 1, num_envs, ...)."""
    f, m = jnp.float32, n_step - 1
    return {"obs": jnp.zeros((m, num_envs, obs_size), f), "action": jnp.zeros((m, num_envs, action_size), f),
            "reward": jnp.zeros((m, num_envs), f), "next_obs": jnp.zeros((m, num_envs, obs_size), f),
            "terminated": jnp.zeros((m, num_envs), f), "truncated": jnp.zeros((m, num_envs), f),
            "done": jnp.zeros((m, num_envs), f)}


def transition(steps: dict[str, jax.Array], gamma: jax.Array) -> dict[str, jax.Array]:
    """The n-step transition starting at step 0 of `steps` (every field (n, envs, ...), oldest first).

    Returns buffer rows (obs, action, reward, next_obs, terminated, truncated, discount), one per env.
    """
    n, envs = steps["reward"].shape
    done = steps["done"] > 0
    gamma = jnp.asarray(gamma, jnp.float32)
    powers = [jnp.ones((), jnp.float32)]
    for _ in range(n):
        powers.append(powers[-1] * gamma)  # gamma^0 .. gamma^n by repeated products
    reward = jnp.zeros((envs,), jnp.float32)
    alive = jnp.ones((envs,), bool)  # no episode end before step j
    last = jnp.full((envs,), n - 1, jnp.int32)
    for j in range(n):
        # where, not a product: a step after the episode end (a NaN blow-up, say) must not leak in
        reward = reward + jnp.where(alive, powers[j] * steps["reward"][j], 0.0)
        last = jnp.where(alive & done[j], jnp.minimum(last, j), last)
        alive = alive & ~done[j]
    env = jnp.arange(envs)
    return {"obs": steps["obs"][0], "action": steps["action"][0], "reward": reward,
            "next_obs": steps["next_obs"][last, env], "terminated": steps["terminated"][last, env],
            "truncated": steps["truncated"][last, env], "discount": jnp.stack(powers[1:])[last]}


def push(window: dict[str, jax.Array], step: dict[str, jax.Array], gamma: jax.Array
         ) -> tuple[dict[str, jax.Array], dict[str, jax.Array]]:
    """(window moved on by `step`, the n-step transition that starts at the window's oldest step)."""
    steps = {k: jnp.concatenate([window[k], step[k][None].astype(window[k].dtype)]) for k in FIELDS}
    return {k: v[1:] for k, v in steps.items()}, transition(steps, gamma)
