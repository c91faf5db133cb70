"""The agent learns a brax env it was not written for: MJX inverted_pendulum (brax 0.14.2).

A random policy keeps the pole up ~6 steps. Default run: a shortened setting (64-wide nets,
tau 0.01, UTD 1/2) that clears random within ~8k env steps. The paper defaults
(tau 0.001 moves the targets 10x slower) need a longer budget: marked slow.
"""

import numpy as np
import pytest
from brax.envs import get_environment

from exojax.agents import ddpg
from exojax.sim.wrappers import wrap_for_training

RANDOM_RETURN = 6.5  # measured: uniform random actions, mean episode length over 250+ episodes


def _pendulum():
    return wrap_for_training(get_environment("inverted_pendulum", backend="mjx"), episode_length=1000)


def _late_return(res, chunks: int) -> float:
    rets = [r["episode/return"] for r in res.metrics[-chunks:] if r["episodes"] > 0]
    return float(np.mean(rets))


def test_learns_inverted_pendulum_short():
    cfg = ddpg.Config(actor_hidden=(64, 64, 64), critic_hidden=(64, 64, 64), tau=0.01, num_envs=16,
                      updates_per_iteration=8, batch_size=128, warmup_steps=1024)
    res = ddpg.train(_pendulum(), cfg, seed=0, num_env_steps=8000, iterations_per_chunk=100)
    first = res.metrics[0]
    assert first["episode/return"] < 2 * RANDOM_RETURN  # mostly warm-up
    assert _late_return(res, 2) > 4 * RANDOM_RETURN


@pytest.mark.slow
def test_learns_inverted_pendulum_default_config():
    res = ddpg.train(_pendulum(), ddpg.Config(), seed=0, num_env_steps=240_000, iterations_per_chunk=1500)
    assert _late_return(res, 3) > 4 * RANDOM_RETURN
