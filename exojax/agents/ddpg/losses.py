"""DDPG / TD3 losses and the parameter updates built on them.

Critic: regress Q(s, a) to y = r + gamma (1 - terminated) min_i Q'_i(s', a'), with
a' = mu'(s') (+ clipped Gaussian smoothing noise for TD3). Truncated transitions bootstrap
(their s' is the finished episode's final observation), terminated ones do not. n-step
transitions carry their own `discount` gamma^k (r is then the discounted k-step sum).
Actor: deterministic policy gradient, maximise Q_1(s, mu(s)); optionally (CAPS) minus penalties on
how much mu moves between consecutive observations and between nearby ones (`smoothness`). (The C51
critic's losses, the same targets as distributions: `exojax.agents.ddpg.distributional`.)
Gradients are averaged over devices with pmean, so parameters stay identical everywhere.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from exojax.agents.ddpg import networks
from exojax.agents.ddpg.normalizer import RunningStats, normalize

# Adam without the step size; the learning rate lives in the (sweepable) hparams.
ADAM = optax.scale_by_adam(b1=0.9, b2=0.999, eps=1e-8)


def optimizer(weight_decay: float = 0.0) -> optax.GradientTransformation:
    """The direction of each step (the caller applies -lr): Adam, or AdamW's decoupled decay on top."""
    if weight_decay == 0.0:
        return ADAM  # the plain Adam state, so runs without decay are unchanged
    return optax.chain(ADAM, optax.add_decayed_weights(weight_decay))


def target_action(target_actor_params: Any, next_obs: jax.Array, key: jax.Array, hp: dict[str, jax.Array], *,
                  actor: networks.Actor) -> jax.Array:
    """a' = mu'(s') plus TD3's smoothing noise (Gaussian, sigma target_noise, clipped), clipped to [-1, 1]."""
    next_action = actor.apply(target_actor_params, next_obs)
    noise = jnp.clip(hp["target_noise"] * jax.random.normal(key, next_action.shape),
                     -hp["target_noise_clip"], hp["target_noise_clip"])
    return jnp.clip(next_action + noise, -1.0, 1.0)


def critic_loss(critic_params: Any, target_actor_params: Any, target_critic_params: Any, batch: dict[str, jax.Array],
                key: jax.Array, hp: dict[str, jax.Array], *, actor: networks.Actor, critic: networks.Critic,
                stats: RunningStats | None, obs_clip: float) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Mean squared TD error summed over critics; aux: q mean."""
    obs = normalize(stats, batch["obs"], obs_clip)
    next_obs = normalize(stats, batch["next_obs"], obs_clip)
    next_action = target_action(target_actor_params, next_obs, key, hp, actor=actor)
    q_next = jnp.min(networks.apply_critics(critic, target_critic_params, next_obs, next_action), axis=0)
    discount = batch["discount"] if "discount" in batch else hp["gamma"]
    target = batch["reward"] + discount * (1.0 - batch["terminated"]) * q_next
    target = jax.lax.stop_gradient(target)
    q = networks.apply_critics(critic, critic_params, obs, batch["action"])
    loss = jnp.sum(jnp.mean(jnp.square(q - target[None]), axis=1))
    return loss, {"q_mean": jnp.mean(q[0])}


def actor_loss(actor_params: Any, critic_params: Any, batch: dict[str, jax.Array], *, actor: networks.Actor,
               critic: networks.Critic, stats: RunningStats | None, obs_clip: float) -> jax.Array:
    """-mean Q_1(s, mu(s))."""
    obs = normalize(stats, batch["obs"], obs_clip)
    q = critic.apply(jax.tree.map(lambda p: p[0], critic_params), obs, actor.apply(actor_params, obs))
    return -jnp.mean(q)


def smoothness(actor_params: Any, batch: dict[str, jax.Array], key: jax.Array, hp: dict[str, jax.Array],
               sigma: float, *, actor: networks.Actor, stats: RunningStats | None, obs_clip: float,
               weights: tuple[float, ...] | None = None) -> jax.Array:
    """CAPS penalties: smooth_temporal mean |mu(s) - mu(s')|_w^2 + smooth_spatial mean |mu(s) - mu(s + sigma e)|_w^2,
    |d|_w^2 = sum_i w_i d_i^2 (w = 1 when `weights` is None)."""
    obs = normalize(stats, batch["obs"], obs_clip)
    mu = actor.apply(actor_params, obs)
    mu_next = actor.apply(actor_params, normalize(stats, batch["next_obs"], obs_clip))
    mu_near = actor.apply(actor_params, obs + sigma * jax.random.normal(key, obs.shape, obs.dtype))

    def norm2(d: jax.Array) -> jax.Array:
        sq = jnp.square(d) if weights is None else jnp.square(d) * jnp.asarray(weights, d.dtype)
        return jnp.mean(jnp.sum(sq, axis=-1))

    return hp["smooth_temporal"] * norm2(mu - mu_next) + hp["smooth_spatial"] * norm2(mu - mu_near)


def adam_step(params: Any, opt_state: Any, grads: Any, lr: jax.Array, opt: optax.GradientTransformation = ADAM
              ) -> tuple[Any, Any]:
    """One Adam (or `opt`, e.g. AdamW) step with learning rate `lr` (a traced scalar, so sweeps can vmap it)."""
    updates, opt_state = opt.update(grads, opt_state, params)
    params = jax.tree.map(lambda p, u: p - lr * u, params, updates)
    return params, opt_state


def soft_update(target: Any, online: Any, tau: jax.Array) -> Any:
    """target <- (1 - tau) target + tau online."""
    return jax.tree.map(lambda t, o: t + tau * (o - t), target, online)


def pmean(tree: Any, axis_name: str | None) -> Any:
    """Average over devices (no-op without an axis)."""
    return tree if axis_name is None else jax.lax.pmean(tree, axis_name)
