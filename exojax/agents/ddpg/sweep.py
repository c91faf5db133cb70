"""Sweeps: many seeds and scalar hyperparameters trained as ONE vmapped compiled program.

Members share every structural setting of `config` (widths, num_envs, batch, ...); each has
its own seed and its own values of the `SWEEPABLE` scalars (actor_lr, critic_lr, gamma,
tau, noise_sigma, target_noise, target_noise_clip), which live as arrays in
`TrainState.hparams`. The chunk is one SPMD program of `vmap(chunk)` over the (ENVS, MEMBERS)
device mesh: leaves carry (env shard, member, ...); members sit on devices where the device
count divides the member count (`exojax.parallel.member_shards`), else their envs are split.
Member i's result equals training `config.replace(**hparams_i)` with seed_i alone up to
float rounding (vmapped matmuls may sum in another order; see tests/test_ddpg_sweep.py).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from exojax.agents.ddpg.config import SWEEPABLE, Config
from exojax.agents.ddpg.state import Params, TrainState, init_device, make_layout, prepare_env, root_key
from exojax.agents.ddpg.loop import default_chunk_iterations, run_chunks, timing
from exojax.agents.ddpg.train import TrainChunk, chunk_body
from exojax.parallel import ENVS, MEMBERS, host_inputs, per_block, spec, spmd, to_host


def member_hparams(config: Config, n: int, hparams: dict[str, Sequence[float] | float] | None) -> dict[str, np.ndarray]:
    """(n,) float32 arrays of every sweepable scalar; unspecified ones take config's value."""
    hparams = dict(hparams or {})
    unknown = sorted(set(hparams) - set(SWEEPABLE))
    if unknown:
        raise ValueError(f"sweep hparams {unknown} cannot be vmapped; sweepable: {', '.join(SWEEPABLE)} "
                         "(structural settings need separate runs)")
    off = sorted(set(hparams) - set(config.sweepable))
    if off:
        raise ValueError(f"sweep hparams {off}: the smoothness terms are compiled only when the base config turns "
                         "them on; set agent.smooth_temporal / agent.smooth_spatial > 0 for every member first")
    out = {}
    for k in config.sweepable:
        v = np.asarray(hparams.get(k, getattr(config, k)), np.float32)
        if v.ndim == 0:
            v = np.full((n,), v, np.float32)
        if v.shape != (n,):
            raise ValueError(f"sweep hparam {k} has {v.shape[0] if v.ndim else 1} values, expected {n} (one per seed)")
        out[k] = v
    return out


def init_sweep(env: Any, config: Config, seeds: Sequence[int], hparams: dict[str, Any] | None = None, *,
               devices: Sequence[Any] | None = None, member_groups: int | None = None) -> TrainState:
    """Initial states of all members: leaves (env shards, members, ...) over the mesh's (ENVS, MEMBERS) axes.

    member_groups: how many device groups the members are spread over (default
    `exojax.parallel.member_shards`); the chunk must be made with the same value.
    """
    env = prepare_env(env)
    n = len(seeds)
    if n < 1:
        raise ValueError("a sweep needs at least one seed")
    lay = make_layout(config, devices, members=n, member_groups=member_groups)
    keys = jnp.stack([root_key(s) for s in seeds])
    hp = member_hparams(config, n, hparams)
    members = jax.vmap(lambda k, h: init_device(env, config, lay, k, h))
    fn = spmd(per_block(members, inputs=0), lay.mesh, in_specs=(spec(MEMBERS), spec(MEMBERS)),
              out_specs=spec(ENVS, MEMBERS))
    return fn(*host_inputs((keys, hp)))


def make_sweep_chunk(env: Any, config: Config, iterations: int, *, members: int,
                     devices: Sequence[Any] | None = None, member_groups: int | None = None) -> TrainChunk:
    """Compiled `chunk(state) -> (state, metrics)` over all `members`; metrics leaves (env shards, members)."""
    env = prepare_env(env)
    lay = make_layout(config, devices, members=members, member_groups=member_groups)
    counter = [0]
    fn = spmd(per_block(jax.vmap(chunk_body(env, config, lay, iterations, counter))), lay.mesh,
              in_specs=spec(ENVS, MEMBERS), out_specs=spec(ENVS, MEMBERS), donate_argnums=0)
    return TrainChunk(fn, counter, iterations, lay)


@dataclasses.dataclass
class SweepResult:
    """Per-member results: metrics rows hold (members,) arrays; params leaves lead with members."""

    config: Config
    seeds: list[int]
    hparams: dict[str, np.ndarray]
    metrics: list[dict[str, Any]]
    params: Params
    state: TrainState

    def member_params(self, i: int) -> Params:
        """Member i's parameters."""
        return jax.tree.map(lambda x: x[i], self.params)

    def summary(self) -> list[dict[str, Any]]:
        """One row per member: seed, its hparams and its last chunk's metrics."""
        last = self.metrics[-1] if self.metrics else {}
        rows = []
        for i, s in enumerate(self.seeds):
            row: dict[str, Any] = {"member": i, "seed": s}
            row.update({k: float(v[i]) for k, v in self.hparams.items()})
            row.update({k: (np.asarray(v)[i].item() if np.ndim(v) else v) for k, v in last.items()})
            rows.append(row)
        return rows


def sweep(env: Any, config: Config, *, seeds: Sequence[int], num_env_steps: int,
          hparams: dict[str, Any] | None = None, iterations_per_chunk: int | None = None,
          devices: Sequence[Any] | None = None, progress_fn: Callable[[dict[str, Any]], None] | None = None,
          member_groups: int | None = None) -> SweepResult:
    """Train every member (seed_i, hparams_i) for `num_env_steps` env steps each, in one program.

    progress_fn(row) gets each chunk's row: (members,) arrays plus the timing fields, whose
    rates are summed over the members.
    """
    env = prepare_env(env)
    seeds = [int(s) for s in seeds]
    hp = member_hparams(config, len(seeds), hparams)
    state = init_sweep(env, config, seeds, hp, devices=devices, member_groups=member_groups)
    total = math.ceil(num_env_steps / config.num_envs)
    chunks: dict[int, TrainChunk] = {}

    def chunk(n: int) -> TrainChunk:
        if n not in chunks:  # a shorter last chunk is a second program
            chunks[n] = make_sweep_chunk(env, config, n, members=len(seeds), devices=devices,
                                         member_groups=member_groups)
        return chunks[n]

    history: list[dict[str, Any]] = []
    per = iterations_per_chunk or default_chunk_iterations(total)
    loop = run_chunks(chunk, state, total_iters=total, chunk_iters=per)
    for row, tick in loop:
        row.update(timing(tick, config.num_envs * len(seeds), config.updates_per_iteration * len(seeds)))
        history.append(row)
        if progress_fn is not None:
            progress_fn(row)
    state = loop.state
    params = jax.tree.map(lambda x: x[0], to_host(state.params))
    return SweepResult(config=config, seeds=seeds, hparams=hp, metrics=history, params=params, state=state)
