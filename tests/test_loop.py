"""`ddpg.run_chunks`, the host loop of every training path: chunk sizes, numbering, checkpoint schedule, stops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exojax.agents.ddpg.loop import run_chunks


@dataclasses.dataclass(frozen=True)
class FakeState:
    iteration: np.ndarray  # (devices,) as a train state's counter


def _chunk(calls: list[int]):
    def make(n: int):
        def fn(state: FakeState):
            calls.append(n)
            return FakeState(state.iteration + n), {"iters": np.full((2,), n), "per_member": np.ones((2, 3))}
        return fn
    return make


def _run(start: int, **kw) -> tuple[list[int], list, object]:
    calls: list[int] = []
    loop = run_chunks(_chunk(calls), FakeState(np.full((2,), start)), **kw)
    ticks = [tick for _, tick in loop]
    return calls, ticks, loop


def test_chunks_to_the_end_with_a_shorter_last_one_and_checkpoints_every_k():
    calls, ticks, loop = _run(0, total_iters=23, chunk_iters=5, checkpoint_every=2)
    assert calls == [5, 5, 5, 5, 3]
    assert [t.chunk for t in ticks] == [1, 2, 3, 4, 5] and [t.done_iters for t in ticks] == [5, 10, 15, 20, 23]
    assert [t.checkpoint for t in ticks] == [False, True, False, True, True]  # and always the last chunk
    assert [t.final for t in ticks] == [False] * 4 + [True]
    assert int(loop.state.iteration[0]) == 23 and loop.chunks_run == 5 and loop.train_s > 0
    assert 0 < loop.cpu_s  # this process's CPU time over the same chunks
    assert all(t.eta_s >= 0 for t in ticks) and ticks[-1].eta_s == 0


def test_host_metrics_are_device_zeros_and_keep_a_member_axis():
    calls: list[int] = []
    loop = run_chunks(_chunk(calls), FakeState(np.zeros((2,), np.int32)), total_iters=4, chunk_iters=4)
    (row, _), = list(loop)
    assert row["iters"] == 4 and isinstance(row["iters"], int)
    assert row["per_member"].shape == (3,)


def test_a_resumed_state_continues_the_numbering_and_stop_after_checkpoints_its_last_chunk():
    calls, ticks, loop = _run(10, total_iters=40, chunk_iters=5, checkpoint_every=4, stop_after=3)
    assert calls == [5, 5, 5] and [t.chunk for t in ticks] == [3, 4, 5]
    assert [t.checkpoint for t in ticks] == [False, True, True]  # chunk 4, and the last of this call
    assert loop.done_iters == 25 and not ticks[-1].final
    calls, ticks, _ = _run(40, total_iters=40, chunk_iters=5)
    assert calls == [] and ticks == []  # already complete: nothing runs


def test_bad_schedule_is_refused():
    with pytest.raises(ValueError, match="checkpoint_every"):
        run_chunks(_chunk([]), FakeState(np.zeros((1,))), total_iters=4, chunk_iters=2, checkpoint_every=0)
