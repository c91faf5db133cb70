"""Training-only desired patterns (`env.extra_desired_set`): drawn at the configured share,
appended after the desired set, absent from explicit (evaluation) envs.

Only `sample_spec` and the env's pattern tables run here (no physics compile).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from exojax import gait
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig

SPEC_FIELDS = ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit")


@pytest.fixture(scope="module")
def envs():
    return ExoGaitEnv(EnvConfig()), ExoGaitEnv(EnvConfig(extra_desired_set="desired_trials",
                                                         extra_desired_probability=0.7))


def test_union_is_desired_then_extras(envs):
    plain, extra = envs
    trials = gait.load_set("desired_trials")
    assert extra.desired_set.names == plain.desired_set.names + trials.names
    assert extra.n_extra_desired == len(trials) == 128 and plain.n_extra_desired == 0
    np.testing.assert_array_equal(extra.episode_lengths[: len(plain.desired_set)], plain.episode_lengths)
    assert extra.max_episode_length() >= plain.max_episode_length()


def test_draw_share_and_unchanged_draws(envs):
    plain, extra = envs
    keys = jax.random.split(jax.random.PRNGKey(5), 4000)
    s0, s1 = jax.vmap(plain.sample_spec)(keys), jax.vmap(extra.sample_spec)(keys)
    n = len(plain.desired_set)
    i0, i1 = np.asarray(s0.desired_index), np.asarray(s1.desired_index)
    from_extra = i1 >= n
    assert abs(from_extra.mean() - 0.7) < 0.03
    # episodes not drawn from the extras are exactly the plain env's draws
    np.testing.assert_array_equal(i1[~from_extra], i0[~from_extra])
    for f in SPEC_FIELDS[1:]:
        np.testing.assert_array_equal(np.asarray(getattr(s0, f)), np.asarray(getattr(s1, f)), err_msg=f)
    assert set(np.unique(i1[from_extra])) == set(range(n, n + extra.n_extra_desired))  # every trial drawn


def test_explicit_set_ignores_extras():
    desired = gait.load_set("desired")
    env = ExoGaitEnv(EnvConfig(extra_desired_set="desired_trials"), desired=desired)
    assert env.desired_set.names == desired.names and env.n_extra_desired == 0


def test_bad_extra_desired_config(tmp_path):
    with pytest.raises(ValueError, match="extra_desired_probability"):
        EnvConfig(extra_desired_probability=1.5)
    with pytest.raises(ValueError, match="repeats pattern names"):
        ExoGaitEnv(EnvConfig(extra_desired_set="desired"))
    with pytest.raises(gait.PatternError, match="no_such_set"):
        ExoGaitEnv(EnvConfig(extra_desired_set=str(tmp_path / "no_such_set")))
