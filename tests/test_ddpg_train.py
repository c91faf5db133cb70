"""Fused train loop: traced once, bitwise reproducible, resume-exact, checkpoints, options, metrics."""

import dataclasses
import math
from pathlib import Path

import jax
import numpy as np
import pytest

from exojax.agents import ddpg
from exojax.agents.ddpg import normalizer as norm_lib
from exojax.agents.ddpg.loop import TIMING_KEYS
from exojax.agents.probes import ProbeEnv

# Every option on, so reproducibility / resume cover TD3, OU noise and normalisation too.
TD3 = ddpg.Config.paper(actor_hidden=(32, 32, 32), critic_hidden=(32, 32, 32), num_envs=4, updates_per_iteration=2,
                        batch_size=32, buffer_size=64, warmup_steps=24, twin_critics=True, target_noise=0.2,
                        policy_delay=2, exploration="ou", normalize_observations=True)


def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(jax.device_get(a)), jax.tree.leaves(jax.device_get(b))
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
                                      for x, y in zip(la, lb))


def _rows(metrics):
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in metrics]


def test_chunk_traced_once_and_counters():
    env = ProbeEnv("action_reward", horizon=5)
    chunk = ddpg.make_train_chunk(env, TD3, 10)
    state = ddpg.init(env, TD3, 3)
    for _ in range(3):
        state, m = chunk(state)
    assert chunk.trace_count == 1
    row = ddpg.host_metrics(m)
    assert row["env_steps"] == 3 * 10 * 4 and row["iteration"] == 30
    # warm-up 24 env steps: 6 iterations act at random; updates start once the 6th has
    # filled the warm-up (env_steps >= 24), so 25 iterations x 2 updates
    assert row["updates"] == (30 - 5) * 2
    assert row["utd"] == pytest.approx(0.5)
    for key in ("episodes", "episode/return", "episode/length", "episode/obs0", "critic_loss", "actor_loss",
                "q_mean", "terminations", "truncations", "reward_mean", "episodes_total"):
        assert key in row and np.isfinite(row[key]), key
    assert row["terminations"] == row["episodes"] == 40  # one-step episodes, 4 envs x 10 iterations


def test_same_seed_bitwise_identical_other_seed_differs():
    env = ProbeEnv("action_reward")
    a = ddpg.train(env, TD3, seed=1, num_env_steps=400, iterations_per_chunk=50)
    b = ddpg.train(env, TD3, seed=1, num_env_steps=400, iterations_per_chunk=50)
    c = ddpg.train(env, TD3, seed=2, num_env_steps=400, iterations_per_chunk=50)
    assert _leaves_equal(a.params, b.params) and _leaves_equal(a.state, b.state)
    assert _rows(a.metrics) == _rows(b.metrics) or all(
        _leaves_equal(x, y) for x, y in zip(_rows(a.metrics), _rows(b.metrics)))
    assert not _leaves_equal(a.params, c.params)


def test_resume_equals_uninterrupted(tmp_path: Path):
    env = ProbeEnv("constant", horizon=7)
    full = ddpg.train(env, TD3, seed=5, num_env_steps=320, iterations_per_chunk=20)
    ckpt = tmp_path / "run"
    half = ddpg.train(env, TD3, seed=5, num_env_steps=160, iterations_per_chunk=20, checkpoint_dir=ckpt)
    assert ddpg.latest_step(ckpt) == 40
    resumed = ddpg.train(env, TD3, seed=5, num_env_steps=320, iterations_per_chunk=20, checkpoint_dir=ckpt)
    assert len(half.metrics) == 2 and len(resumed.metrics) == 4  # history restored from the checkpoint
    assert _leaves_equal(full.state, resumed.state)
    assert _leaves_equal(_rows(full.metrics), _rows(resumed.metrics))
    kept = sorted(int(p.name) for p in ckpt.iterdir() if p.name.isdigit())
    assert kept == [40, 60, 80]  # keep_checkpoints=3


def test_checkpoint_round_trip_and_errors(tmp_path: Path):
    env = ProbeEnv("obs_reward")
    chunk = ddpg.make_train_chunk(env, TD3, 12)
    state, _ = chunk(ddpg.init(env, TD3, 0))
    ddpg.save(tmp_path / "c", state, config=TD3)
    restored, meta = ddpg.restore(tmp_path / "c", ddpg.init(env, TD3, 1))
    assert _leaves_equal(state, restored) and meta["step"] == 12 and meta["config"]["twin_critics"] is True
    ddpg.save(tmp_path / "nobuf", state, save_buffer=False)
    fresh = ddpg.init(env, TD3, 1)
    nobuf, _ = ddpg.restore(tmp_path / "nobuf", fresh)
    assert _leaves_equal(nobuf.params, state.params) and int(np.asarray(nobuf.buffer.size)[0]) == 0
    with pytest.raises(FileNotFoundError, match="missing"):
        ddpg.restore(tmp_path / "missing", fresh)
    for f in (tmp_path / "c" / "12").rglob("*"):
        if f.is_file():
            f.write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"c/12.*corrupt"):
        ddpg.restore(tmp_path / "c", fresh)
    other = TD3.replace(critic_hidden=(16, 16, 16))
    with pytest.raises(ValueError, match="nobuf"):
        ddpg.restore(tmp_path / "nobuf", ddpg.init(env, other, 0))


def test_normalizer_matches_numpy_over_devices():
    x = np.random.default_rng(0).normal(3.0, 2.0, size=(3, 2, 50, 4)).astype(np.float32)  # (updates, dev, n, d)
    upd = jax.pmap(lambda s, b: norm_lib.update(s, b, "d"), axis_name="d", in_axes=(None, 0))
    stats = norm_lib.init(4)
    for batch in x:
        stats = jax.tree.map(lambda v: v[0], upd(stats, batch))
    flat = x.reshape(-1, 4)
    np.testing.assert_allclose(stats.mean, flat.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm_lib.std(stats), flat.std(0), rtol=1e-4)
    assert float(stats.count) == flat.shape[0]


def test_make_policy_single_and_batch():
    env = ProbeEnv("action_reward")
    res = ddpg.train(env, TD3, seed=0, num_env_steps=80, iterations_per_chunk=20)
    policy = ddpg.make_policy(res)
    batch = np.random.default_rng(1).uniform(-1, 1, (5, 2)).astype(np.float32)
    out = np.asarray(policy(batch))
    assert out.shape == (5, 1) and np.all(np.abs(out) <= 1)
    np.testing.assert_allclose(np.asarray(policy(batch[2])), out[2], rtol=1e-6)


def test_config_validation():
    with pytest.raises(ValueError, match="tau"):
        ddpg.Config(tau=2.0)
    with pytest.raises(ValueError, match="actor_hidden"):
        ddpg.Config.paper(actor_hidden=())
    with pytest.raises(ValueError, match="num_envs = 3 must be a multiple"):
        ddpg.init(ProbeEnv("constant"), TD3.replace(num_envs=3), 0)
    assert math.isclose(ddpg.Config().utd, 1.0) and math.isclose(ddpg.Config(updates_per_iteration=4).utd, 4 / 16)


def test_default_recipe_and_the_papers_algorithm():
    """`Config()` is the paper's algorithm plus TD3's three options, TD3's tau and observation
    normalisation; `Config.paper()` is plain DDPG with the paper's tau and raw observations."""
    paper, default = ddpg.Config.paper(), ddpg.Config()
    assert (paper.twin_critics, paper.target_noise, paper.policy_delay, paper.tau, paper.normalize_observations,
            paper.noise_sigma, paper.actor_lr, paper.critic_lr, paper.gamma) == (False, 0.0, 1, 0.001, False, 0.3,
                                                                                1e-3, 1e-3, 0.99)
    changed = {f.name for f in dataclasses.fields(ddpg.Config) if getattr(paper, f.name) != getattr(default, f.name)}
    assert changed == {"twin_critics", "target_noise", "policy_delay", "tau", "normalize_observations"}
    assert (default.twin_critics, default.target_noise, default.policy_delay, default.tau) == (True, 0.2, 2, 0.005)
    assert ddpg.Config.paper(num_envs=8).num_envs == 8 and ddpg.Config.paper(tau=0.01).tau == 0.01
