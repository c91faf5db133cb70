"""Probe envs with known answers: learned Q values and policy match them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax.agents import ddpg
from exojax.agents.ddpg import networks
from exojax.agents.ddpg.state import modules
from exojax.agents.probes import ProbeEnv

SMALL = ddpg.Config.paper(actor_hidden=(64, 64, 64), critic_hidden=(64, 64, 64), num_envs=8, updates_per_iteration=8,
                          batch_size=64, buffer_size=4096, warmup_steps=0, gamma=0.5, tau=0.05, noise_sigma=0.5)


def _fit(kind: str, iterations: int = 400, config: ddpg.Config = SMALL, **kw):
    env = ProbeEnv(kind)
    res = ddpg.train(env, config, seed=0, num_env_steps=config.num_envs * iterations,
                     iterations_per_chunk=iterations, **kw)
    actor, critic = modules(config, 1)

    def q(obs, act):
        return np.asarray(networks.apply_critics(critic, res.params.critic, jnp.asarray(obs), jnp.asarray(act)))[0]

    return res, q, lambda obs: np.asarray(actor.apply(res.params.actor, jnp.asarray(obs)))[:, 0]


@pytest.mark.parametrize("kind, expected", [("constant", 1 / (1 - 0.5)), ("terminal", 1.0)])
def test_constant_reward_bootstraps_truncation_not_termination(kind, expected):
    res, q, _ = _fit(kind)
    acts = np.linspace(-1, 1, 5)[:, None]
    np.testing.assert_allclose(q(np.zeros((5, 1)), acts), expected, atol=0.05)
    last = res.metrics[-1]
    if kind == "constant":
        assert last["terminations"] == 0 and last["truncations"] > 0
        assert last["episode/length"] == 10 and last["episode/return"] == 10
    else:
        assert last["terminations"] == last["episodes"] > 0 and last["truncations"] == 0


def test_action_dependent_reward_finds_optimal_action():
    _, q, pi = _fit("action_reward")
    obs = np.stack([np.linspace(-0.9, 0.9, 7), np.zeros(7)], axis=1)
    np.testing.assert_allclose(pi(obs), 0.5 * obs[:, 0], atol=0.05)
    acts = np.full((7, 1), 0.5)
    np.testing.assert_allclose(q(obs, acts), -np.square(0.5 - 0.5 * obs[:, 0]), atol=0.05)


@pytest.mark.slow  # minutes of compile and rollouts; -m slow runs it
def test_one_and_two_devices_agree_statistically():
    """Observation-dependent reward Q(s) = s, learned on 1 and on 2 devices: different RNG
    streams (so not bitwise), same learned answer (the documented statistical check)."""
    assert jax.device_count() >= 2, "tests/conftest.py should give 2 host devices"
    obs = np.linspace(-0.9, 0.9, 7)[:, None]
    answers = []
    for devices in (jax.devices()[:1], jax.devices()[:2]):
        res, q, _ = _fit("obs_reward", devices=devices)
        answers.append(q(obs, np.zeros((7, 1))))
        assert res.metrics[-1]["env_steps"] == 8 * 400 and res.metrics[-1]["updates"] == 8 * 400
    np.testing.assert_allclose(answers[0], obs[:, 0], atol=0.05)
    np.testing.assert_allclose(answers[1], answers[0], atol=0.05)
    assert not np.array_equal(answers[0], answers[1])  # really different runs
