"""`env.obs.phase_noise`: training episodes observe a phase that is off by a per-episode constant.

The env's pure functions only (no physics step): the drawn offsets, the observed sin / cos
against the offset phase by hand, the goals untouched, evaluation specs exact, and the other
draws unchanged when the option is switched on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax.config import ConfigError, from_dict
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig, ObsConfig

NOISE = 0.08


@pytest.fixture(scope="module")
def envs():
    return ExoGaitEnv(EnvConfig(obs=ObsConfig(phase=True))), ExoGaitEnv(EnvConfig(obs=ObsConfig(phase=True,
                                                                                                  phase_noise=NOISE)))


def _observe(env, spec, phase):
    info = {"qacc": jnp.zeros((env.action_size,)), "stride_time": env._stride_time(spec)}
    return np.asarray(env._observe(env._data0, spec, info, jnp.float32(phase)))


def test_offsets_drawn_and_other_draws_unchanged(envs):
    exact, noisy = envs
    key = jax.random.PRNGKey(5)
    s0, s1 = exact.sample_spec(key), noisy.sample_spec(key)
    assert s0.phase_offset is None
    for f in ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit"):
        assert np.array_equal(np.asarray(getattr(s0, f)), np.asarray(getattr(s1, f))), f
    off = np.asarray(jax.vmap(noisy.sample_spec)(jax.random.split(jax.random.PRNGKey(2), 4000)).phase_offset)
    assert np.abs(off).max() <= NOISE and np.abs(off).mean() == pytest.approx(NOISE / 2, rel=0.05)
    assert abs(off.mean()) < 0.005


def test_observed_phase_is_offset_and_the_rest_exact(envs):
    exact, noisy = envs
    spec = noisy.sample_spec(jax.random.PRNGKey(7))
    off = float(spec.phase_offset)
    assert off != 0.0
    names = [e["name"] for e in noisy.observation_layout]
    i_sin, i_cos = names.index("phase.sin"), names.index("phase.cos")
    plain = spec.replace(phase_offset=None)  # what an evaluation spec is
    for phase in (0.0, 0.3, 0.77):
        o1, o0 = _observe(noisy, spec, phase), _observe(exact, plain, phase)
        want = 2 * np.pi * (phase + off)
        np.testing.assert_allclose([o1[i_sin], o1[i_cos]], [np.sin(want), np.cos(want)], atol=1e-6)
        np.testing.assert_allclose([o0[i_sin], o0[i_cos]], [np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)],
                                   atol=1e-6)
        rest = [i for i in range(len(names)) if i not in (i_sin, i_cos)]
        np.testing.assert_array_equal(o1[rest], o0[rest])  # goals, errors, preview: the true phase's
        np.testing.assert_array_equal(_observe(noisy, plain, phase), o0)  # evaluation: exact


def test_config_checks():
    with pytest.raises((ConfigError, ValueError), match="phase_noise"):
        from_dict(EnvConfig, {"obs": {"phase_noise": 0.1}})  # no phase to disturb
    with pytest.raises((ConfigError, ValueError), match="phase_noise"):
        from_dict(EnvConfig, {"obs": {"phase": True, "phase_noise": 0.7}})
