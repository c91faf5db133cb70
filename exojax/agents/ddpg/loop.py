"""The one host loop of training (`run_chunks`): compiled chunks back to back, the host in between.

Every training path (`ddpg.train`, `ddpg.sweep`, `exojax train`, `exojax sweep`) runs its
chunks through `run_chunks`. Inside a chunk everything stays on the device (one compiled
program, iterations under lax.scan, the state donated); between chunks the loop fetches the
chunk's metrics to the host, times the chunk and says whether a checkpoint is due, then hands
the state to the caller, which writes rows, progress and checkpoints. The schedule depends
only on iteration counts, never on wall time, so a resumed run checkpoints and stops at the
same chunks as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import jax
import numpy as np

from exojax.parallel import host_int, to_host

# Metrics that describe time, not learning: left out of reproducibility comparisons.
TIMING_KEYS = ("wall_s", "env_steps_per_s", "updates_per_s", "eta_s")


@dataclasses.dataclass(frozen=True)
class Tick:
    """Where training stands after a chunk."""

    chunk: int  # chunks done since the start of training (1-based; a resumed run counts the earlier ones)
    iterations: int  # iterations in this chunk
    done_iters: int  # iterations done, this chunk included
    total_iters: int
    chunks_run: int  # chunks run by this `run_chunks` call
    wall_s: float  # this chunk (compile excluded when the chunk was compiled ahead of time)
    train_s: float  # this call's chunks so far
    checkpoint: bool  # a checkpoint is due: every `checkpoint_every` chunks and at the last chunk of the call
    chunk_iters: int  # iterations of a full chunk

    @property
    def final(self) -> bool:
        """True after the last chunk of training."""
        return self.done_iters >= self.total_iters

    @property
    def eta_s(self) -> float:
        """Seconds left at this call's mean chunk time."""
        return self.train_s / self.chunks_run * math.ceil((self.total_iters - self.done_iters) / self.chunk_iters)


def iteration_of(state: Any) -> int:
    """Iterations done by a train state (every device and member holds the same count)."""
    return host_int(state.iteration)


def env_steps_of(state: Any) -> int:
    """Env steps done by a train state (every device and member holds the same count)."""
    return host_int(state.env_steps)


def host_metrics(metrics: dict[str, jax.Array]) -> dict[str, Any]:
    """Shard-replicated metrics (leading env-shard axis, maybe a member axis) -> env shard 0 on host."""
    out = {}
    for k, v in to_host(metrics).items():
        x = np.asarray(v)[0]
        out[k] = x.item() if x.ndim == 0 else x
    return out


def default_chunk_iterations(total_iterations: int) -> int:
    """About 20 progress rows per run, at most 1000 iterations per chunk."""
    return max(1, min(1000, math.ceil(total_iterations / 20)))


def timing(tick: Tick, env_steps_per_iteration: int, updates_per_iteration: int) -> dict[str, float]:
    """The TIMING_KEYS fields of a chunk (rates summed over whatever the per-iteration counts cover)."""
    return {"wall_s": tick.wall_s, "env_steps_per_s": tick.iterations * env_steps_per_iteration / tick.wall_s,
            "updates_per_s": tick.iterations * updates_per_iteration / tick.wall_s, "eta_s": tick.eta_s}


class ChunkLoop:
    """Iterate to run the chunks: each step yields (host metrics, Tick); `state` is the state after it.

    Built by `run_chunks`. `state`, `done_iters`, `chunks_run`, `train_s` and `cpu_s` (this
    process's user + system CPU time over the same chunks, all threads: cpu_s / train_s = 2 is
    both cores of a 2-core machine busy) stay readable after the loop ends or is interrupted
    (KeyboardInterrupt passes through).
    """

    def __init__(self, chunk: Callable[[int], Callable[[Any], tuple[Any, Any]]], state: Any, *, total_iters: int,
                 chunk_iters: int, checkpoint_every: int, stop_after: int | None) -> None:
        if chunk_iters < 1 or checkpoint_every < 1:
            raise ValueError(f"chunk_iters ({chunk_iters}) and checkpoint_every ({checkpoint_every}) must be >= 1")
        self._chunk, self.state = chunk, state
        self.total_iters, self.chunk_iters = total_iters, chunk_iters
        self.checkpoint_every, self.stop_after = checkpoint_every, stop_after
        self.done_iters = iteration_of(state)
        self.chunks_run, self.train_s, self.cpu_s = 0, 0.0, 0.0

    def __iter__(self) -> Iterator[tuple[dict[str, Any], Tick]]:
        while self.done_iters < self.total_iters and (self.stop_after is None or self.chunks_run < self.stop_after):
            n = min(self.chunk_iters, self.total_iters - self.done_iters)
            fn = self._chunk(n)
            t0, c0 = time.perf_counter(), time.process_time()
            self.state, m = fn(self.state)  # the old state is donated: keep only the new one
            row = host_metrics(m)  # blocks until the chunk is done
            dt = time.perf_counter() - t0
            self.cpu_s += time.process_time() - c0
            self.done_iters += n
            self.chunks_run += 1
            self.train_s += dt
            number = math.ceil(self.done_iters / self.chunk_iters)
            last = self.done_iters >= self.total_iters or (self.stop_after is not None
                                                           and self.chunks_run >= self.stop_after)
            yield row, Tick(chunk=number, iterations=n, done_iters=self.done_iters, total_iters=self.total_iters,
                            chunks_run=self.chunks_run, wall_s=dt, train_s=self.train_s,
                            checkpoint=number % self.checkpoint_every == 0 or last, chunk_iters=self.chunk_iters)


def run_chunks(chunk: Callable[[int], Callable[[Any], tuple[Any, Any]]], state: Any, *, total_iters: int,
               chunk_iters: int, checkpoint_every: int = 1, stop_after: int | None = None) -> ChunkLoop:
    """The host loop from `state`'s iteration count to `total_iters`: iterate it for (host metrics, Tick).

    chunk(n) gives the compiled chunk of n iterations (the last chunk is shorter when
    chunk_iters does not divide total_iters); its input state is donated, so read the loop's
    `state` after each step, never an earlier one. stop_after: end after that many chunks of
    this call (the last of them is a checkpoint). A state already at total_iters runs nothing.
    """
    return ChunkLoop(chunk, state, total_iters=total_iters, chunk_iters=chunk_iters,
                     checkpoint_every=checkpoint_every, stop_after=stop_after)
