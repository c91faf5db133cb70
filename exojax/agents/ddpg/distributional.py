"""The C51 critic on a fixed support (Bellemare et al. 2017), as FastTD3 (Seo et al. 2025) trains it.

The critic outputs `num_atoms` logits per (s, a): the probabilities p_i that the return is
z_i = v_min + i dz, dz = (v_max - v_min) / (num_atoms - 1); Q(s, a) = sum_i p_i z_i.

Target of a batch row: the target critic's distribution p' at (s', a'), with a' exactly as
for the scalar critic (`losses.target_action`: TD3's smoothing noise included), each atom
moved to r + d z_j, d = discount (1 - terminated) (discount: gamma, or the n-step row's
gamma^k), clipped to [v_min, v_max] and its mass split between the two atoms around it by
linear interpolation (`project`). So a termination (d = 0) puts all mass on r, and a time
limit bootstraps from the final observation, as in `losses.critic_loss`. Twin critics: per
row, the twin whose target has the lower expected value gives the target of both (FastTD3's
clipped double Q, `lower_twin`). Loss: the cross-entropy of each online critic's
distribution to the target, mean over the batch, summed over the critics. Actor: maximise
the expected value of critic 1, as with the scalar critic.

The projection is dense (each moved atom weighed against every atom, no scatter-add), so it
gives the same bits on every backend; it costs batch x num_atoms^2 per critic update.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from exojax.agents.ddpg import networks
from exojax.agents.ddpg.losses import target_action
from exojax.agents.ddpg.normalizer import RunningStats, normalize


def support(num_atoms: int, v_min: float, v_max: float) -> jax.Array:
    """The atoms z_0 .. z_(num_atoms - 1), evenly spaced from v_min to v_max (float32)."""
    return jnp.linspace(v_min, v_max, num_atoms, dtype=jnp.float32)


def expected_value(logits: jax.Array, z: jax.Array) -> jax.Array:
    """Q = sum_i softmax(logits)_i z_i over the last axis."""
    return jnp.sum(jax.nn.softmax(logits, axis=-1) * z, axis=-1)


def cross_entropy(logits: jax.Array, target: jax.Array) -> jax.Array:
    """-sum_i target_i log softmax(logits)_i over the last axis."""
    return -jnp.sum(target * jax.nn.log_softmax(logits, axis=-1), axis=-1)


def _moved(reward: jax.Array, discount: jax.Array, z: jax.Array) -> jax.Array:
    """r + discount z_j clipped to the support: (batch, atoms)."""
    return jnp.clip(reward[:, None] + discount[:, None] * z, z[0], z[-1])


def project(probs: jax.Array, reward: jax.Array, discount: jax.Array, z: jax.Array) -> jax.Array:
    """The distribution of r + discount Z, Z ~ `probs` on the atoms `z`, projected back onto `z`.

    probs (batch, atoms), reward and discount (batch,) (discount 0: nothing bootstrapped).
    Each moved atom, clipped to [z_0, z_last], gives atom i the share max(0, 1 - |moved - z_i| / dz)
    of its mass: all of it to an atom it lands on, else split between its two neighbours.
    """
    n = z.shape[0]
    dz = (z[-1] - z[0]) / (n - 1)
    pos = (_moved(reward, discount, z) - z[0]) / dz  # in atoms, within [0, n - 1]
    share = jnp.maximum(0.0, 1.0 - jnp.abs(pos[:, :, None] - jnp.arange(n, dtype=pos.dtype)))  # (batch, from, to)
    return jnp.einsum("bj,bji->bi", probs, share, precision=jax.lax.Precision.HIGHEST)


def lower_twin(probs: jax.Array, reward: jax.Array, discount: jax.Array, z: jax.Array) -> jax.Array:
    """Per row, the distribution of probs (critics, batch, atoms) whose target has the lower expected value.

    That value is the projected target's mean, sum_j p_j clip(r + discount z_j) (linear
    interpolation keeps the mean of each clipped atom), so no projection is needed to choose.
    A single critic passes through.
    """
    if probs.shape[0] == 1:
        return probs[0]
    value = jnp.sum(probs * _moved(reward, discount, z)[None], axis=-1)  # (critics, batch)
    pick = jnp.argmin(value, axis=0)
    return jnp.take_along_axis(probs, pick[None, :, None], axis=0)[0]


def target_distribution(target_actor_params: Any, target_critic_params: Any, batch: dict[str, jax.Array],
                        key: jax.Array, hp: dict[str, jax.Array], *, actor: networks.Actor, critic: networks.Critic,
                        stats: RunningStats | None, obs_clip: float, z: jax.Array) -> jax.Array:
    """The projected target distribution of every batch row, (batch, atoms), without gradient."""
    next_obs = normalize(stats, batch["next_obs"], obs_clip)
    next_action = target_action(target_actor_params, next_obs, key, hp, actor=actor)
    probs = jax.nn.softmax(networks.apply_critics(critic, target_critic_params, next_obs, next_action), axis=-1)
    discount = (batch["discount"] if "discount" in batch else hp["gamma"]) * (1.0 - batch["terminated"])
    reward = batch["reward"]
    return jax.lax.stop_gradient(project(lower_twin(probs, reward, discount, z), reward, discount, z))


def critic_loss(critic_params: Any, target_actor_params: Any, target_critic_params: Any, batch: dict[str, jax.Array],
                key: jax.Array, hp: dict[str, jax.Array], *, actor: networks.Actor, critic: networks.Critic,
                stats: RunningStats | None, obs_clip: float, z: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Cross-entropy to the projected target, mean over the batch, summed over critics; aux: q mean
    (critic 1's expected value at the batch's actions, as the scalar critic's q mean)."""
    target = target_distribution(target_actor_params, target_critic_params, batch, key, hp, actor=actor,
                                 critic=critic, stats=stats, obs_clip=obs_clip, z=z)
    obs = normalize(stats, batch["obs"], obs_clip)
    logits = networks.apply_critics(critic, critic_params, obs, batch["action"])  # (critics, batch, atoms)
    loss = jnp.sum(jnp.mean(cross_entropy(logits, target[None]), axis=1))
    return loss, {"q_mean": jnp.mean(expected_value(logits[0], z))}


def actor_loss(actor_params: Any, critic_params: Any, batch: dict[str, jax.Array], *, actor: networks.Actor,
               critic: networks.Critic, stats: RunningStats | None, obs_clip: float, z: jax.Array) -> jax.Array:
    """-mean over the batch of critic 1's expected value at (s, mu(s))."""
    obs = normalize(stats, batch["obs"], obs_clip)
    logits = critic.apply(jax.tree.map(lambda p: p[0], critic_params), obs, actor.apply(actor_params, obs))
    return -jnp.mean(expected_value(logits, z))
