"""Train state pytrees, device layout, key streams and `init`.

Every leaf of a `TrainState` carries a leading axis of env shards (the trainer is an SPMD
program over a device mesh, `exojax.parallel`; a sweep adds a member axis after it).
Parameters, optimiser states, normaliser, hparams and counters are identical on every env
shard; env states, OU noise, per-env exploration sigmas, n-step windows and replay-buffer
shards differ per shard.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from exojax.agents.ddpg import buffer as buffer_lib
from exojax.agents.ddpg import networks, nstep
from exojax.agents.ddpg import normalizer as norm_lib
from exojax.agents.ddpg.config import Config
from exojax.agents.ddpg.losses import optimizer
from exojax.agents.wrappers import AutoResetWrapper, has_autoreset
from exojax.parallel import ENVS, host_inputs, make_mesh, member_shards, per_block, spec, spmd, to_host

AXIS = ENVS
# Key streams: fold_in(root, constant). Fixed constants (not a split count), so adding a new
# consumer never shifts the others.
STREAMS: dict[str, int] = {"init": 1, "env": 2, "explore": 3, "buffer": 4, "target_noise": 5, "sigma": 6}


@struct.dataclass
class Params:
    """Online and target networks plus the observation normaliser (always present)."""

    actor: Any
    critic: Any  # stacked on a leading axis of n_critics
    target_actor: Any
    target_critic: Any
    normalizer: norm_lib.RunningStats


@struct.dataclass
class TrainState:
    """Everything a training run needs to continue bitwise: checkpoint this."""

    params: Params
    actor_opt: Any
    critic_opt: Any
    env_state: Any  # batched brax State of the AutoResetWrapper-ed env (this device's envs)
    buffer: buffer_lib.Buffer  # this device's shard
    ou: jax.Array  # (envs on this device, action_size) OU noise state
    keys: dict[str, jax.Array]  # stream base keys (per device / iteration keys are folded in)
    hparams: dict[str, jax.Array]  # the config's sweepable scalars (`Config.sweepable`) as float32 arrays
    iteration: jax.Array  # int32, iterations done
    env_steps: jax.Array  # int32, env steps done over all envs and devices
    updates: jax.Array  # int32, gradient updates done
    episodes: jax.Array  # int32, episodes completed over all envs
    # Optional parts, None (no leaves) when their option is off, so a state without them is the
    # same pytree as before they existed (and its checkpoints restore unchanged).
    explore_sigma: jax.Array | None = None  # (envs on this device,) per-env sigma (noise_sigma_range)
    window: dict[str, jax.Array] | None = None  # the last n_step - 1 steps per env (exojax.agents.ddpg.nstep)


@dataclasses.dataclass(frozen=True)
class Layout:
    """How the batch splits over the device mesh: env shards (ENVS) x member groups (MEMBERS)."""

    mesh: Any  # jax.sharding.Mesh of env_shards x member_groups devices
    env_shards: int  # devices one member's envs, batch and buffer split over
    member_groups: int  # devices the sweep members are spread over (1 for a single run)
    envs_per_device: int
    batch_per_device: int
    capacity_per_device: int


def make_layout(config: Config, devices: Sequence[Any] | None = None, *, members: int | None = None,
                member_groups: int | None = None) -> Layout:
    """Split num_envs, batch_size and buffer_size over the env shards (each must divide evenly).

    devices=None uses every device of every process (under `jax.distributed` the mesh spans
    the hosts); an explicit list is single-process only. A sweep of `members` spreads them
    over `member_groups` device groups (default `exojax.parallel.member_shards`: members on
    devices where the device count divides the member count) and splits each member's envs
    over the rest; a single run (members=None) splits its envs over every device.
    """
    if devices is None:
        devs = tuple(jax.devices())
    else:
        devs = tuple(devices)
        if not devs:
            raise ValueError("devices must not be empty")
        if jax.process_count() > 1:
            raise ValueError("an explicit device list is single-process only; use devices=None with jax.distributed")
    n = len(devs)
    if members is None:
        groups = 1
    else:
        groups = member_shards(members, n) if member_groups is None else member_groups
        if groups < 1 or n % groups or members % groups:
            raise ValueError(f"member_groups = {groups} must divide both the {members} members and the {n} devices")
    shards = n // groups
    for name in ("num_envs", "batch_size", "buffer_size"):
        v = getattr(config, name)
        if v % shards:
            raise ValueError(f"{name} = {v} must be a multiple of the {shards} devices it is split over")
    return Layout(make_mesh(shards, groups, devs), shards, groups, config.num_envs // shards,
                  config.batch_size // shards, config.buffer_size // shards)


def prepare_env(env: Any) -> Any:
    """The env with an `AutoResetWrapper` on top unless it already has one."""
    return env if has_autoreset(env) else AutoResetWrapper(env)


def modules(config: Config, action_size: int) -> tuple[networks.Actor, networks.Critic]:
    """The flax actor and critic modules of `config`."""
    ln = config.layer_norm
    atoms = config.num_atoms if config.distributional else 0
    return (networks.Actor(tuple(config.actor_hidden), action_size, layer_norm=ln),
            networks.Critic(tuple(config.critic_hidden), layer_norm=ln, atoms=atoms))


def n_critics(config: Config) -> int:
    """2 with twin critics (TD3), else 1."""
    return 2 if config.twin_critics else 1


def hparams_of(config: Config) -> dict[str, jax.Array]:
    """The sweepable scalars of `config` as float32 arrays."""
    return {k: jnp.asarray(getattr(config, k), jnp.float32) for k in config.sweepable}


def root_key(seed: int | jax.Array) -> jax.Array:
    """Raw uint32 key of an int seed (a key passes through)."""
    if isinstance(seed, (int, np.integer)):
        return jax.random.PRNGKey(int(seed))
    return jnp.asarray(seed)


def env_sizes(env: Any) -> tuple[int, int]:
    """(observation size, action size) without running the env (shape evaluation only)."""
    shape = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs.shape
    return int(shape[-1]), int(env.action_size)


def strong(tree: Any) -> Any:
    """Every leaf with a strong (non-weak) dtype.

    Envs return Python-float rewards etc. that become weak-typed arrays; a state whose weak
    flags differ from the previous call's makes the compiled chunk recompile.
    """
    return jax.tree.map(lambda x: jax.lax.convert_element_type(x, jnp.result_type(x)), tree)


def init_device(env: Any, config: Config, lay: Layout, key: jax.Array, hparams: dict[str, jax.Array]) -> TrainState:
    """One env shard's (one member's) initial train state; runs inside the SPMD program over AXIS."""
    dev = jax.lax.axis_index(AXIS)
    streams = {name: jax.random.fold_in(key, c) for name, c in STREAMS.items()}
    obs_size, action_size = env_sizes(env)
    if config.smooth_weights is not None and len(config.smooth_weights) != action_size:
        raise ValueError(f"smooth_weights has {len(config.smooth_weights)} values; the env has {action_size} actions "
                         "(give one weight per action)")
    actor, critic = modules(config, action_size)
    k_actor, k_critic = jax.random.split(streams["init"])
    actor_params = actor.init(k_actor, jnp.zeros((1, obs_size)))
    critic_params = networks.init_critics(critic, k_critic, n_critics(config), obs_size, action_size)
    env_keys = jax.random.split(jax.random.fold_in(streams["env"], dev), lay.envs_per_device)
    env_state = strong(jax.vmap(env.reset)(env_keys))
    params = Params(actor=actor_params, critic=critic_params, target_actor=actor_params, target_critic=critic_params,
                    normalizer=norm_lib.init(obs_size))
    zero = jnp.zeros((), jnp.int32)
    sigma = None
    if config.noise_sigma_range is not None:  # fixed per env for the run: drawn once from the "sigma" stream
        lo, hi = config.noise_sigma_range
        sigma = jax.random.uniform(jax.random.fold_in(streams["sigma"], dev), (lay.envs_per_device,),
                                   jnp.float32, lo, hi)
    window = nstep.init(config.n_step, lay.envs_per_device, obs_size, action_size) if config.n_step > 1 else None
    opt = optimizer(config.weight_decay)
    return TrainState(
        params=params, actor_opt=opt.init(actor_params), critic_opt=opt.init(critic_params), env_state=env_state,
        buffer=buffer_lib.init(lay.capacity_per_device, obs_size, action_size, discount=config.n_step > 1),
        ou=jnp.zeros((lay.envs_per_device, action_size), jnp.float32),
        keys={k: streams[k] for k in ("explore", "buffer", "target_noise")},
        hparams={k: jnp.asarray(v, jnp.float32) for k, v in hparams.items()},
        iteration=zero, env_steps=zero, updates=zero, episodes=zero, explore_sigma=sigma, window=window)


def init(env: Any, config: Config, seed: int | jax.Array, *, devices: Sequence[Any] | None = None) -> TrainState:
    """Initial train state for `seed`: leaves (env shards, ...), split over the mesh's ENVS axis."""
    env = prepare_env(env)
    lay = make_layout(config, devices)
    fn = spmd(per_block(lambda k, hp: init_device(env, config, lay, k, hp), inputs=0), lay.mesh,
              in_specs=(spec(), spec()), out_specs=spec(ENVS))
    return fn(*host_inputs((root_key(seed), hparams_of(config))))


def unreplicate(tree: Any) -> Any:
    """Env shard 0's copy of a replicated pytree, as host numpy arrays (on every process)."""
    return jax.tree.map(lambda x: x[0], to_host(tree))
