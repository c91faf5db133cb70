"""The fine-tuning program: `init`, `make_chunk` (updates fused under lax.scan, one SPMD program over the
host devices), `gradient_stats`.

The actor is any `apply_fn(params, obs) -> action`; the env any brax `Env` whose step is
differentiable (MJX is JAX). One update, on every device:

    start = stop_gradient(env states)            # where the last update ended
    loss  = mean over envs and H steps of loss_fn(state after the step)
            (+ value_weight x value_fn(end state) / H, the SHAC tail, where given)
    grads = pmean over devices of d loss / d params, clipped to max_grad_norm, Adam step
    env states <- the rollout's end states       # finished episodes reset (AutoResetWrapper)

A gradient that is not finite leaves params and optimiser untouched; the update is counted in
the metrics (`skipped`), never hidden.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import Env
from flax import struct

from exojax.agents.apg.config import Config
from exojax.agents.wrappers import AutoResetWrapper, has_autoreset
from exojax.parallel import ENVS, make_mesh, per_block, spec, spmd

AXIS = ENVS
ApplyFn = Callable[[Any, jax.Array], jax.Array]
# loss_fn(state after a step) -> (per-step objectives, shape (k,) or scalar, {name: per-step metric})
LossFn = Callable[[Any], tuple[jax.Array, dict[str, jax.Array]]]
# value_fn(actor params, end state) -> the loss expected after the horizon, discounted to the rollout's start
ValueFn = Callable[[Any, Any], jax.Array]


@struct.dataclass
class State:
    """Fine-tuning state; every leaf has a leading axis of local devices (params identical on each)."""

    params: Any
    opt_state: Any
    env_state: Any  # (devices, envs per device, ...)
    iteration: jax.Array  # updates done


class SurrogateGradient(Env):
    """`forward`'s step values with `differentiable`'s derivatives: value = f(s, a), gradient = that of g(s, a).

    Both envs must share one state structure (the same env with another solver setting, say).
    The rollout then follows the accurate trajectory while its Jacobians come from the model
    JAX can differentiate, evaluated on that trajectory.
    """

    def __init__(self, differentiable: Env, forward: Env) -> None:
        self.differentiable, self.forward = differentiable, forward

    def reset(self, rng: jax.Array) -> Any:
        """The forward env's reset."""
        return self.forward.reset(rng)

    def step(self, state: Any, action: jax.Array) -> Any:
        """forward.step's values, differentiable.step's gradient (float leaves; others from forward)."""
        exact = jax.lax.stop_gradient(self.forward.step(state, action))
        approx = self.differentiable.step(state, action)

        def mix(e, d):
            if jnp.issubdtype(jnp.result_type(e), jnp.floating):
                return d + jax.lax.stop_gradient(e - d)
            return e

        return jax.tree_util.tree_map(mix, exact, approx)

    @property
    def observation_size(self) -> int:
        return self.forward.observation_size

    @property
    def action_size(self) -> int:
        return self.forward.action_size

    @property
    def backend(self) -> str:
        return self.forward.backend


def optimizer(config: Config) -> optax.GradientTransformation:
    """Global-norm clip, then Adam."""
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(config.learning_rate))


def _prepare(env: Any) -> Any:
    return env if has_autoreset(env) else AutoResetWrapper(env)


def _split(config: Config, n_dev: int) -> int:
    if config.num_envs % n_dev:
        raise ValueError(f"finetune.num_envs = {config.num_envs} must be a multiple of the device count {n_dev}")
    return config.num_envs // n_dev


def spread(env: Any, apply_fn: ApplyFn, params: Any, states: Any, key: jax.Array, max_steps: int) -> Any:
    """Step each env a random 0..max_steps-1 control steps with the actor, so the batch covers the cycle."""
    n = jax.tree_util.tree_leaves(states)[0].shape[0]
    target = jax.random.randint(key, (n,), 0, max_steps)

    def body(s, t):
        s1 = jax.vmap(env.step)(s, jax.vmap(apply_fn, in_axes=(None, 0))(params, s.obs))
        go = t < target
        pick = lambda a, b: jnp.where(go.reshape((n,) + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
        return jax.tree_util.tree_map(pick, s1, s), None

    states, _ = jax.lax.scan(body, states, jnp.arange(max_steps))
    return states


def init(env: Any, apply_fn: ApplyFn, params: Any, config: Config, *, seed: int, spread_steps: int,
         devices: list[Any] | None = None) -> State:
    """Replicate params, build the Adam state and `num_envs` env states spread over `spread_steps` steps."""
    env = _prepare(env)
    devs = jax.local_devices() if devices is None else list(devices)
    per = _split(config, len(devs))
    root = jax.random.PRNGKey(seed)

    def one(dev_index):
        k_reset, k_spread = jax.random.split(jax.random.fold_in(root, dev_index))  # the device's own streams
        states = jax.vmap(env.reset)(jax.random.split(k_reset, per))
        states = spread(env, apply_fn, params, states, k_spread, spread_steps)
        return State(params=params, opt_state=optimizer(config).init(params), env_state=states,
                     iteration=jnp.zeros((), jnp.int32))

    fn = spmd(per_block(one), make_mesh(len(devs), 1, devs), in_specs=spec(AXIS), out_specs=spec(AXIS))
    return fn(np.arange(len(devs), dtype=np.int32))


def rollout(env: Any, apply_fn: ApplyFn, loss_fn: LossFn, params: Any, state: Any, horizon: int,
            remat: bool) -> tuple[Any, jax.Array, dict[str, jax.Array], jax.Array]:
    """(end state, per-step objectives (horizon, k), per-step metrics, whether an episode ended inside the
    horizon) of one env from `state` (held constant)."""
    step = jax.checkpoint(env.step) if remat else env.step

    def body(s, _):
        s1 = step(s, apply_fn(params, s.obs))
        loss, aux = loss_fn(s1)
        return s1, (jnp.atleast_1d(loss), aux, s1.done)

    end, (losses, aux, done) = jax.lax.scan(body, jax.lax.stop_gradient(state), None, length=horizon)
    return end, losses, aux, jnp.any(done > 0)


def rollout_loss(env: Any, apply_fn: ApplyFn, loss_fn: LossFn, params: Any, state: Any, horizon: int,
                 remat: bool, value_fn: ValueFn | None = None, value_weight: float = 0.0
                 ) -> tuple[jax.Array, tuple[Any, dict[str, jax.Array]]]:
    """Per-objective mean loss (k,) of one env over `horizon` steps from `state` (held constant), its end state
    and metrics; with `value_fn` and `value_weight` > 0 one more objective, the SHAC tail
    value_weight x value_fn(end) / horizon, so the objectives sum to the horizon's loss plus the tail."""
    end, losses, aux, ended = rollout(env, apply_fn, loss_fn, params, state, horizon, remat)
    objectives = losses.mean(0)
    if value_fn is not None and value_weight > 0:
        # An episode that ended inside the horizon leaves the next episode's start as the end state, whose
        # value is not this rollout's future: no tail then.
        tail = jnp.where(ended, 0.0, value_weight * value_fn(params, end) / horizon)
        objectives = jnp.concatenate([objectives, jnp.reshape(tail, (1,)).astype(objectives.dtype)])
    return objectives, (end, {k: v.mean() for k, v in aux.items()})


def simplex_projection(v: jax.Array) -> jax.Array:
    """The Euclidean projection of `v` onto the probability simplex (Duchi et al. 2008)."""
    u = jnp.sort(v)[::-1]
    css = jnp.cumsum(u)
    j = jnp.arange(1, v.shape[0] + 1)
    rho = jnp.max(jnp.where(u - (css - 1) / j > 0, j, 0))
    theta = (css[rho - 1] - 1) / rho
    return jnp.maximum(v - theta, 0.0)


def min_norm_weights(gram: jax.Array, iterations: int = 100) -> jax.Array:
    """Weights w on the simplex minimising |sum_j w_j g_j|^2 = w' gram w (projected gradient descent)."""
    k = gram.shape[0]
    lr = 1.0 / jnp.maximum(jnp.trace(gram), 1e-30)

    def body(_, w):
        return simplex_projection(w - lr * (gram @ w))

    return jax.lax.fori_loop(0, iterations, body, jnp.full((k,), 1.0 / k))


def _update(env: Any, apply_fn: ApplyFn, loss_fn: LossFn, config: Config, value_fn: ValueFn | None):
    opt = optimizer(config)

    def batch_objectives(params, states):
        losses, (ends, aux) = jax.vmap(
            lambda s: rollout_loss(env, apply_fn, loss_fn, params, s, config.horizon, config.remat, value_fn,
                                   config.value_weight))(states)
        return losses.mean(0), (ends, {k: v.mean() for k, v in aux.items()})

    def update(st: State, _):
        objectives, vjp, (ends, aux) = jax.vjp(lambda p: batch_objectives(p, st.env_state), st.params, has_aux=True)
        k = objectives.shape[0]
        extra = {}
        if config.combine == "sum" or k == 1:
            grads = jax.lax.pmean(vjp(jnp.ones((k,)))[0], AXIS)
        else:  # one gradient per objective, then the common descent direction
            per = jax.lax.pmean(jax.vmap(lambda e: vjp(e)[0])(jnp.eye(k)), AXIS)
            flat = jnp.concatenate([x.reshape(k, -1) for x in jax.tree_util.tree_leaves(per)], axis=1)
            w = min_norm_weights(flat @ flat.T)
            grads = jax.tree_util.tree_map(lambda g: jnp.tensordot(w, g, axes=1), per)
            extra = {f"weight_{j}": w[j] for j in range(k)}
        loss = objectives.sum()
        norm = optax.tree.norm(grads)
        finite = jnp.isfinite(norm)
        updates, opt_state = opt.update(grads, st.opt_state, st.params)
        params = optax.apply_updates(st.params, updates)
        keep = lambda new, old: jnp.where(finite, new, old)  # noqa: E731
        params = jax.tree_util.tree_map(keep, params, st.params)
        opt_state = jax.tree_util.tree_map(keep, opt_state, st.opt_state)
        metrics = {"loss": jax.lax.pmean(loss, AXIS), "grad_norm": norm, "skipped": 1.0 - finite.astype(jnp.float32),
                   **{n: jax.lax.pmean(v, AXIS) for n, v in aux.items()}, **extra}
        return State(params=params, opt_state=opt_state, env_state=ends, iteration=st.iteration + 1), metrics

    return update


def make_chunk(env: Any, apply_fn: ApplyFn, loss_fn: LossFn, config: Config, updates: int, *,
               value_fn: ValueFn | None = None, devices: list[Any] | None = None
               ) -> Callable[[State], tuple[State, dict[str, jax.Array]]]:
    """Compiled `chunk(state) -> (state, metrics)` of `updates` updates (metrics: means over the chunk,
    `skipped` summed; the input state is donated). `value_fn`: the SHAC tail, needed when
    `config.value_weight` > 0."""
    if config.value_weight > 0 and value_fn is None:
        raise ValueError(f"finetune.value_weight = {config.value_weight} needs a value function (value_fn)")
    env = _prepare(env)
    update = _update(env, apply_fn, loss_fn, config, value_fn)

    def chunk(st: State):
        st, m = jax.lax.scan(update, st, None, length=updates)
        out = {k: v.mean() for k, v in m.items()}
        out["skipped"] = m["skipped"].sum()
        out["grad_norm_max"] = m["grad_norm"].max()
        return st, out

    devs = jax.local_devices() if devices is None else list(devices)
    return spmd(per_block(chunk), make_mesh(len(devs), 1, devs), in_specs=spec(AXIS), out_specs=spec(AXIS),
                donate_argnums=0)


def gradient_stats(env: Any, apply_fn: ApplyFn, loss_fn: LossFn, params: Any, states: Any,
                   horizons: tuple[int, ...], remat: bool = True) -> dict[str, jax.Array]:
    """Per-env gradients from each of `states` (one device, batched) at every horizon: their health.

    One rollout of max(horizons) steps per env and one backward pass per horizon (the gradient of
    the mean loss over the first h steps is the rollout's vjp with weights 1/h on those steps), so
    all horizons share one compiled program. Per horizon (arrays over `horizons`):
    nan_share: envs whose gradient is not finite; norm_median / norm_max: of the finite ones;
    snr: |mean g|^2 / (mean |g_i - mean g|^2 / n), how far the batch mean stands above its own
    sampling noise (>> 1: a usable descent direction at this batch size); loss: the mean loss.
    """
    env = _prepare(env)
    h_max = max(horizons)
    weights = jnp.stack([jnp.where(jnp.arange(h_max) < h, 1.0 / h, 0.0) for h in horizons])

    def per_step_losses(p, s):  # the objectives' sum at each step
        return rollout(env, apply_fn, loss_fn, p, s, h_max, remat)[1].sum(axis=1)

    def one(s):
        losses, vjp = jax.vjp(lambda p: per_step_losses(p, s), params)
        g = jax.vmap(lambda w: vjp(w)[0])(weights)
        flat = jnp.concatenate([x.reshape(len(horizons), -1) for x in jax.tree_util.tree_leaves(g)], axis=1)
        return weights @ losses, flat

    losses, g = jax.vmap(one)(states)  # (envs, H), (envs, H, P)
    norms = jnp.linalg.norm(g, axis=2)
    ok = jnp.isfinite(norms)
    n_ok = jnp.maximum(ok.sum(0), 1)
    g_ok = jnp.where(ok[..., None], g, 0.0)
    mean = g_ok.sum(0) / n_ok[:, None]
    var = jnp.where(ok, jnp.sum((g_ok - mean[None]) ** 2, axis=2), 0.0).sum(0) / n_ok
    finite_norms = jnp.where(ok, norms, jnp.nan)
    return {"nan_share": 1.0 - ok.mean(0), "norm_median": jnp.nanmedian(finite_norms, axis=0),
            "norm_max": jnp.nanmax(finite_norms, axis=0), "snr": jnp.sum(mean ** 2, axis=1) / (var / n_ok),
            "loss": jnp.nanmean(jnp.where(ok, losses, jnp.nan), axis=0)}
