"""Shared helpers of the learner-option tests: bitwise equality of pytrees and the resume check."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import numpy as np

from exojax.agents import ddpg
from exojax.agents.probes import ProbeEnv


def leaves_equal(a: Any, b: Any) -> bool:
    """Same structure and bitwise-equal leaves (NaN equal to NaN)."""
    la, lb = jax.tree.leaves(jax.device_get(a)), jax.tree.leaves(jax.device_get(b))
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
                                      for x, y in zip(la, lb))


def check_reproducible_and_resumes(cfg: ddpg.Config, tmp_path: Path) -> tuple[Any, dict]:
    """Same seed twice -> identical states; 5 chunks, checkpoint, restore, 5 more == 10 straight.

    Returns the 10-chunk state and the checkpoint's metadata, for the caller's own checks."""
    env = ProbeEnv("constant", horizon=3)
    chunk = ddpg.make_train_chunk(env, cfg, 4)

    def run(state, n):
        for _ in range(n):
            state, m = chunk(state)
        return state, m

    full, m_full = run(ddpg.init(env, cfg, 7), 10)
    again, m_again = run(ddpg.init(env, cfg, 7), 10)
    assert leaves_equal(full, again) and leaves_equal(m_full, m_again)
    half, _ = run(ddpg.init(env, cfg, 7), 5)
    ddpg.save(tmp_path / "c", half, config=cfg)
    restored, meta = ddpg.restore(tmp_path / "c", ddpg.init(env, cfg, 0))
    resumed, m_resumed = run(restored, 5)
    assert leaves_equal(full, resumed) and leaves_equal(m_full, m_resumed)
    return full, meta
