"""A vmapped sweep (seeds x hyperparameters, one compiled program) equals its members run alone."""

import jax
import numpy as np
import pytest

from exojax.agents import ddpg
from exojax.agents.ddpg.loop import TIMING_KEYS
from exojax.agents.probes import ProbeEnv

CFG = ddpg.Config.paper(actor_hidden=(32, 32, 32), critic_hidden=(32, 32, 32), num_envs=4, updates_per_iteration=2,
                        batch_size=32, buffer_size=256, warmup_steps=8)
SEEDS = [0, 1, 2]
HP = {"actor_lr": [1e-3, 3e-4, 1e-3], "tau": [0.01, 0.005, 0.02], "noise_sigma": [0.3, 0.1, 0.5],
      "gamma": [0.9, 0.99, 0.5], "critic_lr": [1e-3, 1e-3, 3e-3]}


def test_sweep_equals_members_one_by_one():
    env = ProbeEnv("action_reward")
    res = ddpg.sweep(env, CFG, seeds=SEEDS, hparams=HP, num_env_steps=160, iterations_per_chunk=20)
    assert res.metrics[-1]["critic_loss"].shape == (3,)  # per-member metrics
    rows = res.summary()
    assert [r["seed"] for r in rows] == SEEDS and rows[1]["tau"] == pytest.approx(0.005)
    for i, seed in enumerate(SEEDS):
        cfg = CFG.replace(**{k: v[i] for k, v in HP.items()})
        one = ddpg.train(env, cfg, seed=seed, num_env_steps=160, iterations_per_chunk=20)
        mine, theirs = jax.tree.leaves(res.member_params(i)), jax.tree.leaves(one.params)
        # vmapped matmuls may accumulate in another order: equal to float32 rounding, not bitwise
        for a, b in zip(mine, theirs):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
        for row_s, row_1 in zip(res.metrics, one.metrics):
            for k, v in row_1.items():
                if k not in TIMING_KEYS:
                    np.testing.assert_allclose(np.asarray(row_s[k])[i], v, rtol=1e-4, atol=1e-5, err_msg=k)
    # members really differ
    assert not np.allclose(jax.tree.leaves(res.member_params(0))[0], jax.tree.leaves(res.member_params(1))[0])


def test_members_on_devices_or_envs_split():
    """2 members on 2 devices: one member per device by default (state (1 env shard, 2 members); that each is the
    run of its seed on one device, tests/test_ddpg_c51.py checks); member_groups=1 splits both members' envs over
    both devices, as a 2-device run."""
    env = ProbeEnv("action_reward")
    placed = jax.eval_shape(lambda: ddpg.init_sweep(env, CFG, [0, 1]))  # shapes only: nothing runs
    assert placed.iteration.shape == (1, 2)
    split = ddpg.sweep(env, CFG, seeds=[0, 1], num_env_steps=80, iterations_per_chunk=10, member_groups=1)
    assert split.state.iteration.shape == (2, 2)
    one = ddpg.train(env, CFG, seed=1, num_env_steps=80, iterations_per_chunk=10)
    for a, b in zip(jax.tree.leaves(split.member_params(1)), jax.tree.leaves(one.params)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)  # vmapped matmuls: float32 rounding
    with pytest.raises(ValueError, match="member_groups = 2 must divide"):
        ddpg.init_sweep(env, CFG, [0, 1, 2], member_groups=2)


def test_sweep_rejects_structural_hparams():
    with pytest.raises(ValueError, match="batch_size"):
        ddpg.init_sweep(ProbeEnv("constant"), CFG, [0, 1], {"batch_size": [32, 64]})
    with pytest.raises(ValueError, match="tau has 3 values, expected 2"):
        ddpg.init_sweep(ProbeEnv("constant"), CFG, [0, 1], {"tau": [0.1, 0.2, 0.3]})
