"""Residual policy on a PD prior: the training wrapper, the numpy loader and the JAX policy
controller apply one law, checked against hand computation and against the `pd` baseline.

No physics runs here: the env is built for its observation layout only.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from exojax import policy as policy_lib
from exojax.eval import controllers
from exojax.experiment import make_env
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig, ObsConfig, ResidualConfig
from exojax.sim.wrappers import ResidualPDWrapper, residual_prior

CFG = EnvConfig(obs=ObsConfig(phase=True, preview_steps=(1, 2)), residual=ResidualConfig(enabled=True, scale=0.5))


@pytest.fixture(scope="module")
def env():
    return ExoGaitEnv(CFG)


def _obs(env, n, seed=0):
    return np.random.default_rng(seed).uniform(-0.3, 0.3, (n, env.observation_size)).astype(np.float32)


def _hand(obs, residual):
    """The law written out per joint: layout `paper` puts velocity at 3 and error at 5 of 7 per joint."""
    kp, kd = (9600.0, 4800.0, 2400.0), (40.0, 10.0, 5.0)
    out = np.zeros(residual.shape)
    for j in range(3):
        pd = np.clip((kp[j] * obs[..., 7 * j + 5] - kd[j] * obs[..., 7 * j + 3]) / 220.0, -1, 1)
        out[..., j] = np.clip(pd + 0.5 * residual[..., j], -1, 1)
    return out


def test_prior_indices_and_law(env):
    prior = residual_prior(env, CFG.residual)
    names = [e["name"] for e in env.observation_layout]
    assert [names[i] for i in prior["error_index"]] == ["hip_r.error", "knee_r.error", "ankle_r.error"]
    assert [names[i] for i in prior["velocity_index"]] == ["hip_r.velocity", "knee_r.velocity", "ankle_r.velocity"]
    obs, res = _obs(env, 50), np.random.default_rng(1).uniform(-1, 1, (50, 3))
    np.testing.assert_allclose(policy_lib.apply_prior(prior, obs, res), _hand(obs, res), rtol=1e-6)
    assert np.abs(_hand(obs, res)).max() == 1.0  # the sample reaches the clip


class _Echo:
    """Stands in for the env: its step returns the command it received as the observation."""

    def step(self, state, action):
        return state.replace(obs=action)


def test_wrapper_sends_total_command(env):
    wrapped = ResidualPDWrapper(_Echo(), residual_prior(env, CFG.residual))
    obs, res = _obs(env, 1, seed=2)[0], np.array([0.9, -0.4, 0.1], np.float32)
    state = State(pipeline_state=None, obs=jnp.asarray(obs), reward=jnp.zeros(()), done=jnp.zeros(()))
    np.testing.assert_allclose(np.asarray(wrapped.step(state, jnp.asarray(res)).obs), _hand(obs, res), rtol=1e-5)


def test_make_env_wraps_only_when_enabled():
    assert isinstance(make_env(CFG), ResidualPDWrapper)
    assert isinstance(make_env(EnvConfig()), ExoGaitEnv)


def _write_policy(folder: Path, env, prior, kernels):
    layers = {f"layer_{i}_{k}": v for i, (w, b) in enumerate(kernels) for k, v in (("kernel", w), ("bias", b))}
    np.savez(folder / "actor.npz", **layers, obs_mean=np.zeros(env.observation_size, np.float32),
             obs_std=np.ones(env.observation_size, np.float32))
    manifest = {"format": policy_lib.FORMAT, "prior": prior,
                "network": {"obs_size": env.observation_size, "action_size": 3, "n_layers": len(kernels)},
                "obs_normalization": {"enabled": False, "clip": 5.0},
                "action": {"scale": [220.0] * 3, "names": ["exo_hip_r", "exo_knee_r", "exo_ankle_r"]},
                "observation_layout": env.observation_layout}
    (folder / "manifest.json").write_text(json.dumps(manifest))


def test_zero_residual_is_the_pd_baseline(env, tmp_path):
    n = env.observation_size
    _write_policy(tmp_path, env, residual_prior(env, CFG.residual),
                  [(np.zeros((n, 8), np.float32), np.zeros(8, np.float32)),
                   (np.zeros((8, 3), np.float32), np.zeros(3, np.float32))])
    obs = _obs(env, 40, seed=3)
    pd = controllers.pd(env)
    want = np.stack([np.asarray(pd(jnp.asarray(o), None)) for o in obs])
    np.testing.assert_allclose(policy_lib.load(tmp_path)(obs), want, atol=1e-6)


def test_numpy_and_jax_policy_agree(env, tmp_path):
    rng = np.random.default_rng(4)
    n = env.observation_size
    _write_policy(tmp_path, env, residual_prior(env, CFG.residual),
                  [(rng.normal(0, 0.5, (n, 16)).astype(np.float32), rng.normal(0, 0.1, 16).astype(np.float32)),
                   (rng.normal(0, 0.5, (16, 3)).astype(np.float32), rng.normal(0, 0.1, 3).astype(np.float32))])
    obs = _obs(env, 40, seed=5)
    ctrl = controllers.policy(env, tmp_path)
    jax_act = np.stack([np.asarray(ctrl(jnp.asarray(o), None)) for o in obs])
    np_act = policy_lib.load(tmp_path)(obs)
    np.testing.assert_allclose(np_act, jax_act, atol=1e-5)
    assert np.abs(np_act - _hand(obs, np.zeros_like(np_act))).max() > 0.05  # the residual does act


def test_bad_prior_and_config(env, tmp_path):
    prior = residual_prior(env, CFG.residual)
    del prior["kd"]
    n = env.observation_size
    _write_policy(tmp_path, env, prior, [(np.zeros((n, 3), np.float32), np.zeros(3, np.float32))])
    with pytest.raises(ValueError, match="manifest.json.*prior"):
        policy_lib.load(tmp_path)
    with pytest.raises(ValueError, match="residual.scale"):
        ResidualConfig(scale=0.0)
    with pytest.raises(ValueError, match="gains must be >= 0"):
        ResidualConfig(kp=(9600.0, -1.0, 2400.0))


def test_per_joint_scale_prior_on_the_ankle_alone(env, tmp_path):
    """kp = kd = 0 at hip and knee with joint scale 1: those joints are the plain actor's output."""
    res = ResidualConfig(enabled=True, kp=(0.0, 0.0, 600.0), kd=(0.0, 0.0, 5.0), joint_scale=(1.0, 1.0, 0.5))
    prior = residual_prior(env, res)
    assert prior["residual_scale"] == [1.0, 1.0, 0.5]
    assert residual_prior(env, CFG.residual)["residual_scale"] == 0.5  # one number when all joints share it
    rng = np.random.default_rng(7)
    n = env.observation_size
    kernels = [(rng.normal(0, 0.5, (n, 16)).astype(np.float32), rng.normal(0, 0.1, 16).astype(np.float32)),
               (rng.normal(0, 0.5, (16, 3)).astype(np.float32), rng.normal(0, 0.1, 3).astype(np.float32))]
    _write_policy(tmp_path, env, prior, kernels)
    obs = _obs(env, 40, seed=8)
    x = obs.astype(np.float64)
    for w, b in kernels[:-1]:
        x = np.maximum(x @ w + b, 0.0)
    actor = np.tanh(x @ kernels[-1][0] + kernels[-1][1])
    want = actor.copy()
    want[:, 2] = np.clip(np.clip((600.0 * obs[:, 19] - 5.0 * obs[:, 17]) / 220.0, -1, 1) + 0.5 * actor[:, 2], -1, 1)
    np.testing.assert_allclose(policy_lib.load(tmp_path)(obs), want, atol=1e-6)
    ctrl = controllers.policy(env, tmp_path)
    np.testing.assert_allclose(np.stack([np.asarray(ctrl(jnp.asarray(o), None)) for o in obs]), want, atol=1e-5)
    with pytest.raises(ValueError, match="joint_scale"):
        ResidualConfig(joint_scale=(1.0, 0.5))
    with pytest.raises(ValueError, match="joint_scale"):
        ResidualConfig(joint_scale=(1.0, 0.0, 0.5))
