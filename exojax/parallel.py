"""Device meshes, SPMD programs and processes: one compiled program over the devices of every process.

Training, evaluation and the benchmarks run as `jax.jit` of `jax.shard_map` over a `Mesh` with
two axes: ENVS (the env batch and the replay buffer split into shards, gradients averaged
over it) and MEMBERS (sweep members placed on devices: independent learners, no
collectives). Arrays keep one leading axis per mesh axis they are split over, the layout
`pmap` gave them, so train states and checkpoints have the same shapes on one device, on
several, and over several processes. Under `jax.distributed` (`join`) the mesh spans every
process's devices; CPU collectives then go through gloo.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

ENVS = "devices"  # the env / replay-shard axis (the pmap axis name the collectives already use)
MEMBERS = "members"  # the sweep-member axis


def join(coordinator: str, num_processes: int, process_id: int) -> None:
    """Join a multi-process run (`jax.distributed.initialize`), CPU collectives through gloo.

    Call before any jax computation. Every process runs the same command with its own process_id.
    """
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id {process_id} must be in 0..{num_processes - 1} "
                         f"(--num-processes {num_processes})")
    if ":" not in coordinator:
        raise ValueError(f"--coordinator {coordinator!r} must be HOST:PORT, e.g. 127.0.0.1:12355")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)


def barrier(name: str) -> None:
    """Wait until every process gets here (nothing to wait for in a single process)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def agreed(value: int) -> int:
    """Process 0's value on every process (a filesystem check whose answer must not depend on when each process
    looked)."""
    if jax.process_count() == 1:
        return value
    from jax.experimental import multihost_utils

    return int(multihost_utils.broadcast_one_to_all(np.int32(value)))


def member_shards(members: int, devices: int) -> int:
    """How many device groups a sweep of `members` spreads its members over on `devices` devices.

    gcd(members, devices): members on devices when the device count divides the member count
    (no collectives), envs split over devices when the two share no factor, a mix between.
    """
    return math.gcd(members, devices)


def make_mesh(env_shards: int, members: int = 1, devices: Sequence[Any] | None = None) -> Mesh:
    """A (ENVS, MEMBERS) mesh of env_shards x members devices (default: every device of every process)."""
    devs = list(jax.devices() if devices is None else devices)
    if env_shards * members != len(devs):
        raise ValueError(f"a mesh of {env_shards} env shards x {members} member groups needs "
                         f"{env_shards * members} devices, got {len(devs)}")
    return Mesh(np.array(devs, dtype=object).reshape(env_shards, members), (ENVS, MEMBERS))


def spec(*axes: str | None) -> PartitionSpec:
    """A PartitionSpec of the leading axes (the rest unsplit)."""
    return PartitionSpec(*axes)


def per_block(fn: Callable[..., Any], inputs: int = 1, outputs: int = 1) -> Callable[..., Any]:
    """`fn` of one device's data: `inputs` leading axes (size 1 in a block) dropped from every argument
    leaf on the way in, `outputs` size-1 leading axes put on every result leaf on the way out."""
    def block(*args: Any) -> Any:
        inner = jax.tree.map(lambda x: x.reshape(x.shape[inputs:]), args)
        return jax.tree.map(lambda x: x.reshape((1,) * outputs + x.shape), fn(*inner))

    return block


def spmd(fn: Callable[..., Any], mesh: Mesh, in_specs: Any, out_specs: Any,
         donate_argnums: int | tuple[int, ...] = ()) -> Callable[..., Any]:
    """jit(shard_map(fn)): `fn` runs on each device's block; collectives name ENVS / MEMBERS.

    Replication is not checked (check_vma=False), as under pmap: values the program averages
    over ENVS (parameters, metrics) are identical on every device by construction.
    """
    mapped = jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
    return jax.jit(mapped, donate_argnums=donate_argnums)


def host_inputs(tree: Any) -> Any:
    """Leaves as host numpy arrays, the same value on every process (a process's own device arrays cannot enter
    a program over every process's devices); traced leaves (under jax.eval_shape) pass through."""
    return jax.tree.map(lambda x: x if isinstance(x, jax.core.Tracer) else np.asarray(x), tree)


def _spans_processes(x: Any) -> bool:
    """Whether an array's devices belong to several processes (the same answer on every process)."""
    return isinstance(x, jax.Array) and len({d.process_index for d in x.sharding.device_set}) > 1


def to_host(tree: Any) -> Any:
    """Every leaf as a whole host numpy array on every process; an array over several processes' devices is
    gathered (a collective: every process must call this with the same tree)."""
    def one(x: Any) -> np.ndarray:
        if _spans_processes(x):
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(jax.device_get(x))

    return jax.tree.map(one, tree)


def host_int(x: Any) -> int:
    """A counter held equal on every device and member (iteration, env steps) as a host int (a collective when
    `x` spans processes, as `to_host`)."""
    return int(to_host(x).reshape(-1)[0])


def take_member(tree: Any, member: int) -> Any:
    """`x[:, member]` of every leaf of an (env shards, members, ...) tree, replicated on every device of every
    process: each process can read it and orbax can save it, wherever the member was placed."""
    return _member_taker(member)(tree)


@functools.lru_cache(maxsize=None)
def _member_taker(member: int) -> Callable[[Any], Any]:
    everywhere = NamedSharding(Mesh(np.array(jax.devices(), dtype=object), ("all",)), PartitionSpec())
    return jax.jit(lambda t: jax.tree.map(lambda x: x[:, member], t), out_shardings=everywhere)
