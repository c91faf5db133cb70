"""The fused training step (`make_train_chunk`) and the thin host loop (`train`).

One *iteration* steps every env once with the noisy policy (uniform random actions during
warm-up), inserts the transitions into the replay buffer, updates the observation
normaliser, then runs `updates_per_iteration` gradient updates (a `lax.scan`, each update
samples its own batch). A *chunk* is `iterations` iterations under `lax.scan`, compiled
once as one SPMD program over the device mesh (`exojax.parallel.spmd`): envs, buffer shards
and per-shard RNG (fold_in of the shard index) are split; gradients are pmean-ed, so
parameters stay identical. The host sees the train state again only between chunks
(progress, logging, checkpoints), in the host loop of `exojax.agents.ddpg.loop.run_chunks`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from exojax.agents.ddpg import buffer as buffer_lib
from exojax.agents.ddpg import distributional, losses, networks, noise, nstep, schedules
from exojax.agents.ddpg import normalizer as norm_lib
from exojax.agents.ddpg.config import Config
from exojax.agents.ddpg.loop import default_chunk_iterations, run_chunks, timing
from exojax.agents.ddpg.state import (AXIS, Layout, Params, TrainState, env_sizes, init, make_layout, modules,
                                      prepare_env, strong, unreplicate)
from exojax.parallel import ENVS, per_block, spec, spmd

def make_iteration(env: Any, config: Config, lay: Layout, trace_counter: list[int] | None = None
                   ) -> Callable[[TrainState], tuple[TrainState, dict[str, jax.Array]]]:
    """One iteration for one env shard (and one sweep member); runs inside the SPMD program over AXIS."""
    obs_size, action_size = env_sizes(env)
    actor, critic = modules(config, action_size)
    clip = config.obs_clip
    use_norm = config.normalize_observations
    G = config.updates_per_iteration
    n_step = config.n_step
    # past warm-up after the first step (n-step: the first transitions arrive at iteration n_step - 1)
    always_update = config.warmup_steps <= config.num_envs and n_step == 1
    opt = losses.optimizer(config.weight_decay)
    lr_factor = schedules.lr_factor(config)  # None: constant, the lr is exactly hp's
    if config.distributional:
        z = distributional.support(config.num_atoms, config.v_min, config.v_max)
        critic_loss = functools.partial(distributional.critic_loss, z=z)
        actor_loss = functools.partial(distributional.actor_loss, z=z)
    else:
        critic_loss, actor_loss = losses.critic_loss, losses.actor_loss

    noise_factor = schedules.noise_factor(config)

    def lr(hp: dict[str, jax.Array], name: str, n_upd: jax.Array) -> jax.Array:
        return hp[name] if lr_factor is None else hp[name] * lr_factor(n_upd)

    def update_once(carry: tuple, g: jax.Array, *, buf: buffer_lib.Buffer, stats: Any, k_buf: jax.Array,
                    k_tn: jax.Array, hp: dict[str, jax.Array]) -> tuple[tuple, dict[str, jax.Array]]:
        params, aopt, copt, n_upd = carry
        batch = buffer_lib.sample(buf, jax.random.fold_in(k_buf, g), lay.batch_per_device)
        (closs, aux), cgrads = jax.value_and_grad(critic_loss, has_aux=True)(
            params.critic, params.target_actor, params.target_critic, batch, jax.random.fold_in(k_tn, g), hp,
            actor=actor, critic=critic, stats=stats, obs_clip=clip)
        critic_p, copt = losses.adam_step(params.critic, copt, losses.pmean(cgrads, AXIS), lr(hp, "critic_lr", n_upd),
                                          opt)

        def actor_and_targets(args: tuple) -> tuple[tuple, jax.Array, jax.Array]:
            actor_p, aopt_, t_actor, t_critic = args

            def objective(a_p: Any) -> jax.Array:
                loss = actor_loss(a_p, critic_p, batch, actor=actor, critic=critic, stats=stats, obs_clip=clip)
                if config.smoothing:  # its own noise stream: this update's target-noise key, folded with 1
                    k_smooth = jax.random.fold_in(jax.random.fold_in(k_tn, g), 1)
                    loss = loss + losses.smoothness(a_p, batch, k_smooth, hp, config.smooth_sigma, actor=actor,
                                                    stats=stats, obs_clip=clip, weights=config.smooth_weights)
                return loss

            aloss, agrads = jax.value_and_grad(objective)(actor_p)
            actor_p, aopt_ = losses.adam_step(actor_p, aopt_, losses.pmean(agrads, AXIS), lr(hp, "actor_lr", n_upd),
                                              opt)
            t_actor = losses.soft_update(t_actor, actor_p, hp["tau"])
            t_critic = losses.soft_update(t_critic, critic_p, hp["tau"])
            return (actor_p, aopt_, t_actor, t_critic), aloss, jnp.ones((), jnp.float32)

        args = (params.actor, aopt, params.target_actor, params.target_critic)
        if config.policy_delay == 1:
            (actor_p, aopt, t_actor, t_critic), aloss, did = actor_and_targets(args)
        else:
            (actor_p, aopt, t_actor, t_critic), aloss, did = jax.lax.cond(
                n_upd % config.policy_delay == 0, actor_and_targets,
                lambda a: (a, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.float32)), args)
        params = params.replace(actor=actor_p, critic=critic_p, target_actor=t_actor, target_critic=t_critic)
        m = {"critic_loss": closs, "actor_loss": aloss, "actor_updated": did, "q_mean": aux["q_mean"]}
        return (params, aopt, copt, n_upd + 1), losses.pmean(m, AXIS)

    def iteration(state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        if trace_counter is not None:
            trace_counter[0] += 1  # Python side effect: runs once per trace, never per step
        dev = jax.lax.axis_index(AXIS)
        hp = state.hparams

        def key(name: str) -> jax.Array:
            return jax.random.fold_in(jax.random.fold_in(state.keys[name], dev), state.iteration)

        k_noise, k_random = jax.random.split(key("explore"))
        p = state.params
        stats = p.normalizer if use_norm else None
        obs = state.env_state.obs
        mu = actor.apply(p.actor, norm_lib.normalize(stats, obs, clip))
        ou = state.ou
        sigma = hp["noise_sigma"] if state.explore_sigma is None else state.explore_sigma[:, None]
        if noise_factor is not None:
            sigma = sigma * noise_factor(state.env_steps)
        if config.exploration == "ou":
            ou = noise.ou_step(k_noise, ou, sigma, config.ou_theta, config.ou_dt)
            act = jnp.clip(mu + ou, -1.0, 1.0)
        else:
            act = noise.gaussian(k_noise, mu, sigma)
        random_act = jax.random.uniform(k_random, act.shape, minval=-1.0, maxval=1.0)
        act = jnp.where(state.env_steps < config.warmup_steps, random_act, act)

        nstate = strong(jax.vmap(env.step)(state.env_state, act))
        done = jnp.asarray(nstate.done, jnp.float32)
        trunc = jnp.asarray(nstate.info["truncation"], jnp.float32) if "truncation" in nstate.info \
            else jnp.zeros_like(done)
        terminated = done * (1.0 - trunc)
        reward = jnp.asarray(nstate.reward, jnp.float32)
        step = {"obs": obs, "action": act, "reward": reward, "next_obs": nstate.info["final_obs"],
                "terminated": terminated, "truncated": trunc}
        window = state.window
        if n_step == 1:
            buf = buffer_lib.insert(state.buffer, step)
        else:  # insert the n-step transition of the window's oldest step, once the window is full
            window, rows = nstep.push(window, {**step, "done": done}, hp["gamma"])
            buf = jax.lax.cond(state.iteration >= n_step - 1, lambda b: buffer_lib.insert(b, rows), lambda b: b,
                               state.buffer)
        if config.exploration == "ou":
            ou = noise.ou_reset(ou, done)
        normalizer = norm_lib.update(p.normalizer, obs, AXIS) if use_norm else p.normalizer
        env_steps = state.env_steps + config.num_envs
        p = p.replace(normalizer=normalizer)
        stats = normalizer if use_norm else None  # frozen for this iteration's updates

        body = lambda c, g: update_once(c, g, buf=buf, stats=stats, k_buf=key("buffer"),  # noqa: E731
                                        k_tn=key("target_noise"), hp=hp)

        def do_updates(carry: tuple) -> tuple[tuple, dict[str, jax.Array]]:
            carry, m = jax.lax.scan(body, carry, jnp.arange(G, dtype=jnp.int32))
            n_actor = jnp.sum(m["actor_updated"])
            out = {"critic_loss": jnp.mean(m["critic_loss"]), "q_mean": jnp.mean(m["q_mean"]),
                   "actor_loss": jnp.sum(m["actor_loss"]) / jnp.maximum(n_actor, 1.0),
                   "actor_updates": n_actor, "updated": jnp.ones((), jnp.float32)}
            return carry, out

        def no_updates(carry: tuple) -> tuple[tuple, dict[str, jax.Array]]:
            z = jnp.zeros((), jnp.float32)
            return carry, {"critic_loss": z, "q_mean": z, "actor_loss": z, "actor_updates": z, "updated": z}

        carry = (p, state.actor_opt, state.critic_opt, state.updates)
        if always_update:
            carry, um = do_updates(carry)
        else:
            ready = env_steps >= config.warmup_steps
            if n_step > 1:
                ready = ready & (state.iteration >= n_step - 1)
            carry, um = jax.lax.cond(ready, do_updates, no_updates, carry)
        p, aopt, copt, updates = carry

        ep_done = jnp.asarray(nstate.info["episode_done"], jnp.float32)
        psum = lambda x: jax.lax.psum(jnp.sum(x), AXIS)  # noqa: E731
        n_ep = psum(ep_done)
        m = {"episodes": n_ep, "terminations": psum(terminated), "truncations": psum(trunc),
             "reward_sum": psum(reward), **um}
        for k, v in nstate.info["episode"].items():
            m[f"episode_sum/{k}"] = psum(jnp.asarray(v, jnp.float32) * ep_done)
        new = state.replace(params=p, actor_opt=aopt, critic_opt=copt, env_state=nstate, buffer=buf, ou=ou,
                            window=window, iteration=state.iteration + 1, env_steps=env_steps, updates=updates,
                            episodes=state.episodes + n_ep.astype(jnp.int32))
        return new, m

    return iteration


def reduce_metrics(per_it: dict[str, jax.Array], state: TrainState, config: Config) -> dict[str, jax.Array]:
    """Per-iteration metrics (leading axis = iteration) -> one row for the chunk."""
    n_ep = jnp.sum(per_it["episodes"])
    n_upd_it = jnp.sum(per_it["updated"])
    nan = jnp.float32(jnp.nan)

    def over_updates(x: jax.Array) -> jax.Array:
        return jnp.where(n_upd_it > 0, jnp.sum(x * per_it["updated"]) / jnp.maximum(n_upd_it, 1.0), nan)

    n_actor = jnp.sum(per_it["actor_updates"])
    out = {
        "env_steps": state.env_steps, "updates": state.updates, "iteration": state.iteration,
        "episodes_total": state.episodes, "utd": jnp.float32(config.utd),
        "episodes": n_ep, "terminations": jnp.sum(per_it["terminations"]),
        "truncations": jnp.sum(per_it["truncations"]),
        "reward_mean": jnp.sum(per_it["reward_sum"]) / (per_it["reward_sum"].shape[0] * config.num_envs),
        "critic_loss": over_updates(per_it["critic_loss"]), "q_mean": over_updates(per_it["q_mean"]),
        "actor_loss": jnp.where(n_actor > 0, jnp.sum(per_it["actor_loss"] * per_it["actor_updates"])
                                / jnp.maximum(n_actor, 1.0), nan),
    }
    for k, v in per_it.items():
        if k.startswith("episode_sum/"):
            name = k.split("/", 1)[1]
            out[f"episode/{name}"] = jnp.where(n_ep > 0, jnp.sum(v) / jnp.maximum(n_ep, 1.0), nan)
    return out


def chunk_body(env: Any, config: Config, lay: Layout, iterations: int, trace_counter: list[int] | None = None
               ) -> Callable[[TrainState], tuple[TrainState, dict[str, jax.Array]]]:
    """`iterations` iterations under lax.scan plus the chunk's metrics row (one device, one member)."""
    iteration = make_iteration(env, config, lay, trace_counter)

    def run(state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        state, per_it = jax.lax.scan(lambda s, _: iteration(s), state, None, length=iterations)
        return state, reduce_metrics(per_it, state, config)

    return run


class TrainChunk:
    """A compiled chunk: `chunk(state) -> (state, metrics)`; the input state is donated.

    `trace_count` says how many times the iteration body was traced (1 after any number of
    calls with same-shaped states).
    """

    def __init__(self, fn: Callable, counter: list[int], iterations: int, layout: Layout) -> None:
        self._fn, self._counter, self.iterations, self.layout = fn, counter, iterations, layout

    def __call__(self, state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        return self._fn(state)

    @property
    def trace_count(self) -> int:
        """Traces of the iteration body so far."""
        return self._counter[0]


def make_train_chunk(env: Any, config: Config, iterations: int, *, devices: Sequence[Any] | None = None) -> TrainChunk:
    """One compiled function running `iterations` fused iterations on every device.

    Takes and returns a `TrainState` from `init` (donated: do not reuse the input); metrics
    are replicated over devices (take `[0]`, or use `host_metrics`).
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    env = prepare_env(env)
    lay = make_layout(config, devices)
    counter = [0]
    fn = spmd(per_block(chunk_body(env, config, lay, iterations, counter)), lay.mesh, in_specs=spec(ENVS),
              out_specs=spec(ENVS), donate_argnums=0)
    return TrainChunk(fn, counter, iterations, lay)


@dataclasses.dataclass
class TrainResult:
    """What `train` returns: final params (host numpy), metrics rows, the final train state."""

    params: Params  # device 0's copy, numpy leaves
    config: Config
    metrics: list[dict[str, Any]]
    state: TrainState  # device-resident (leading device axis); continue with make_train_chunk
    network: dict[str, Any]  # networks.network_spec, saved beside params


def format_progress(row: dict[str, Any], total_env_steps: int) -> str:
    """One human-readable progress line."""
    ret = row.get("episode/return", float("nan"))
    return (f"env steps {row['env_steps']:>10,d}/{total_env_steps:,d}  updates {row['updates']:>9,d}  "
            f"UTD {row['utd']:.4g}  return {ret:9.3f}  critic {row['critic_loss']:.3g}  "
            f"{row['env_steps_per_s']:,.0f} env steps/s  {row['updates_per_s']:,.0f} updates/s  "
            f"ETA {row['eta_s']:,.0f} s")


def train(env: Any, config: Config, *, seed: int, num_env_steps: int,
          progress_fn: Callable[[dict[str, Any]], None] | None = None, checkpoint_dir: str | Path | None = None,
          checkpoint_every: int = 1, keep_checkpoints: int = 3, save_buffer: bool = True,
          iterations_per_chunk: int | None = None, devices: Sequence[Any] | None = None,
          verbose: bool = False) -> TrainResult:
    """Train DDPG / TD3 on a brax `env` for `num_env_steps` env steps (rounded up to whole iterations).

    progress_fn(row) is called after every chunk with its metrics row (plus wall_s,
    env_steps_per_s, updates_per_s, eta_s); verbose=True prints a progress line to stderr.
    With checkpoint_dir, the state is saved (orbax, atomic, last `keep_checkpoints` kept)
    every `checkpoint_every` chunks and at the end, and an existing checkpoint there is
    resumed from (same config and chunking give bitwise the same result as an
    uninterrupted run). save_buffer=False leaves the replay buffer out of checkpoints.
    """
    from exojax.agents.ddpg import checkpoint as ckpt

    if num_env_steps < 1:
        raise ValueError(f"num_env_steps must be >= 1, got {num_env_steps}")
    env = prepare_env(env)
    total_iters = math.ceil(num_env_steps / config.num_envs)
    total_steps = total_iters * config.num_envs
    chunk_iters = iterations_per_chunk or default_chunk_iterations(total_iters)
    state = init(env, config, seed, devices=devices)
    history: list[dict[str, Any]] = []
    if checkpoint_dir is not None and ckpt.latest_step(checkpoint_dir) is not None:
        state, meta = ckpt.restore(checkpoint_dir, state)
        history = list(meta.get("metrics", []))
    chunks: dict[int, TrainChunk] = {}

    def chunk(n: int) -> TrainChunk:
        if n not in chunks:  # a shorter last chunk is a second program
            chunks[n] = make_train_chunk(env, config, n, devices=devices)
        return chunks[n]

    loop = run_chunks(chunk, state, total_iters=total_iters, chunk_iters=chunk_iters,
                      checkpoint_every=checkpoint_every)
    for row, tick in loop:
        row.update(timing(tick, config.num_envs, config.updates_per_iteration))
        history.append(row)
        if progress_fn is not None:
            progress_fn(row)
        if verbose:
            print(format_progress(row, total_steps), file=sys.stderr, flush=True)
        if checkpoint_dir is not None and tick.checkpoint:
            ckpt.save(checkpoint_dir, loop.state, config=config, metrics=history, keep=keep_checkpoints,
                      save_buffer=save_buffer)
    state = loop.state
    obs_size, action_size = env_sizes(env)
    support = (config.num_atoms, config.v_min, config.v_max) if config.distributional else None
    spec = networks.network_spec(obs_size, action_size, config.actor_hidden, config.critic_hidden,
                                 2 if config.twin_critics else 1, layer_norm=config.layer_norm, support=support)
    return TrainResult(params=unreplicate(state.params), config=config, metrics=history, state=state, network=spec)


def make_policy(result: TrainResult | Params, config: Config | None = None) -> Callable[[Any], jax.Array]:
    """Deterministic policy obs -> action in [-1, 1] (jitted; a single obs or a batch)."""
    params = result.params if isinstance(result, TrainResult) else result
    config = result.config if isinstance(result, TrainResult) else config
    if config is None:
        raise ValueError("make_policy(params) needs the config the params were trained with")
    actor_params = params.actor
    action_size = int(np.shape(jax.tree.leaves(actor_params["params"]["out"]["bias"])[0])[-1])
    actor, _ = modules(config, action_size)
    stats = params.normalizer if config.normalize_observations else None
    clip = config.obs_clip

    @jax.jit
    def policy(obs: jax.Array) -> jax.Array:
        return actor.apply(actor_params, norm_lib.normalize(stats, jnp.asarray(obs, jnp.float32), clip))

    return policy
