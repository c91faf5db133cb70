"""AutoResetWrapper: final_obs, per-env episode lengths, episode stats, info keys, fresh resets."""

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

from exojax.agents.probes import ProbeEnv
from exojax.agents.wrappers import AutoResetWrapper, has_autoreset, wrap_for_training


class Counter(Env):
    """obs = [episode id, step]; reward = step; metric m = 2*step; no rng in info, own key 'k'."""

    def __init__(self, length: int) -> None:
        self.length = length

    def reset(self, rng):
        ident = jax.random.uniform(rng, ())
        z = jnp.zeros(())
        return State(None, jnp.stack([ident, z]), z, z, {"m": z}, {"k": z})

    def step(self, state, action):
        t = state.obs[1] + 1
        done = jnp.where(t >= self.length, 1.0, 0.0)
        return state.replace(obs=jnp.stack([state.obs[0], t]), reward=t, done=done, metrics={"m": 2 * t},
                             info={**state.info, "k": state.info["k"] + 1})

    observation_size = property(lambda self: 2)
    action_size = property(lambda self: 1)
    backend = property(lambda self: "test")


def _roll(env, n_steps, n_envs=3, seed=0):
    state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(seed), n_envs))
    step = jax.jit(jax.vmap(env.step))
    out = []
    for _ in range(n_steps):
        state = step(state, jnp.zeros((n_envs, 1)))
        out.append(jax.device_get(state))
    return out


def test_final_obs_stats_and_fresh_reset():
    env = AutoResetWrapper(Counter(3))
    states = _roll(env, 7)
    s3 = states[2]  # third step: every env ends its episode
    np.testing.assert_array_equal(s3.done, 1.0)
    np.testing.assert_array_equal(s3.info["final_obs"][:, 1], 3.0)  # last obs of the episode
    np.testing.assert_array_equal(s3.obs[:, 1], 0.0)  # the new episode's first obs
    assert np.all(s3.obs[:, 0] != states[1].obs[:, 0])  # a fresh reset (new key), not a cached one
    np.testing.assert_array_equal(s3.info["episode_done"], 1.0)
    np.testing.assert_allclose(s3.info["episode"]["return"], 1 + 2 + 3)
    np.testing.assert_allclose(s3.info["episode"]["length"], 3)
    np.testing.assert_allclose(s3.info["episode"]["m"], (2 + 4 + 6) / 3)  # episode mean of the metric
    np.testing.assert_array_equal(s3.reward, 3.0)  # the transition's reward
    np.testing.assert_array_equal(s3.info["k"], 0.0)  # env info key kept, reset with the env
    np.testing.assert_array_equal(states[1].info["k"], 2.0)
    np.testing.assert_array_equal(states[1].info["episode_done"], 0.0)
    np.testing.assert_array_equal(states[1].info["final_obs"], states[1].obs)
    np.testing.assert_array_equal(states[5].info["episode_done"], 1.0)  # second episode ends at step 6
    assert np.all(states[5].obs[:, 0] != s3.obs[:, 0])  # each episode draws a new reset key


def test_per_env_episode_lengths_and_truncation_flag():
    env = AutoResetWrapper(ProbeEnv("constant", horizon=6, horizon_min=2))
    states = _roll(env, 40, n_envs=5)
    keys = set(jax.device_get(env.env.reset(jax.random.PRNGKey(0))).info)
    assert keys <= set(states[0].info)  # all env info keys intact
    for e in range(5):
        ends = [t for t, s in enumerate(states) if s.done[e]]
        lengths = np.diff([-1] + ends)
        assert lengths.min() >= 2 and lengths.max() <= 6
        for t in ends:  # truncation ends, and the wrapper reports the true episode length
            assert states[t].info["truncation"][e] == 1.0
            assert states[t].info["episode"]["length"][e] == lengths[ends.index(t)]
            assert states[t].info["episode"]["return"][e] == lengths[ends.index(t)]
    all_lengths = {int(x) for s in states for x, d in zip(s.info["episode"]["length"], s.done) if d}
    assert len(all_lengths) >= 3  # envs really have different episode lengths


def test_wrap_for_training_with_brax_episode_wrapper():
    env = wrap_for_training(Counter(1000), episode_length=4)
    assert has_autoreset(env)
    states = _roll(env, 9, n_envs=2)
    s = states[3]
    np.testing.assert_array_equal(s.done, 1.0)
    np.testing.assert_array_equal(s.info["truncation"], 1.0)  # time limit = truncation
    np.testing.assert_array_equal(s.info["final_obs"][:, 1], 4.0)
    np.testing.assert_array_equal(s.info["steps"], 0.0)  # brax's step counter reset with the env
    np.testing.assert_array_equal(states[4].info["truncation"], 0.0)
    np.testing.assert_array_equal(states[7].info["episode"]["return"], 1 + 2 + 3 + 4)
