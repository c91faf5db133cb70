"""The paper's reward against hand computation, and env config validation (no physics)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from exojax.config import ConfigError, from_dict
from exojax.sim.env_config import EnvConfig
from exojax.sim.reward import RewardWeights, tracking_reward

D = math.radians


def test_reward_inside_band_is_five_times_negative_summed_error():
    q = jnp.array([D(10.0), D(30.0), D(-5.0)])
    goal = jnp.array([D(12.0), D(25.0), D(-5.0)])
    lo = jnp.array([D(-20.0), D(0.0), D(-20.0)])
    hi = jnp.array([D(30.0), D(60.0), D(15.0)])
    r, parts = tracking_reward(q, goal, lo, hi, RewardWeights())
    expected = -5.0 * (D(2.0) + D(5.0) + 0.0)
    assert float(r) == pytest.approx(expected, rel=1e-6)
    assert float(parts["reward_band"]) == 0.0


def test_reward_above_max_adds_ramp_penalty():
    # hip 25 deg above a max of 30 (band 20 -> q_max = 50): ramp = 5 deg.
    q = jnp.array([D(55.0), 0.0, 0.0])
    goal = jnp.array([D(30.0), 0.0, 0.0])
    lo = jnp.array([D(-10.0), 0.0, D(-10.0)])
    hi = jnp.array([D(30.0), D(60.0), D(10.0)])
    r, parts = tracking_reward(q, goal, lo, hi, RewardWeights())
    assert float(parts["reward_tracking"]) == pytest.approx(-5.0 * D(25.0), rel=1e-6)
    assert float(parts["reward_band"]) == pytest.approx(-D(5.0), rel=1e-6)
    assert float(r) == pytest.approx(-5.0 * D(25.0) - D(5.0), rel=1e-6)


def test_reward_below_min_with_custom_weights():
    # ankle at -45 with pattern min -15 (q_min = -35): ramp 10 deg; knee 2 deg error.
    w = RewardWeights(w_tracking=2.0, w_band=3.0, joint_weights=(1.0, 0.5, 2.0))
    q = jnp.array([0.0, D(12.0), D(-45.0)])
    goal = jnp.array([0.0, D(10.0), D(-15.0)])
    lo = jnp.array([D(-10.0), D(0.0), D(-15.0)])
    hi = jnp.array([D(30.0), D(60.0), D(10.0)])
    r, _ = tracking_reward(q, goal, lo, hi, w)
    expected = 2.0 * -(0.5 * D(2.0) + 2.0 * D(30.0)) + 3.0 * -(2.0 * D(10.0))
    assert float(r) == pytest.approx(expected, rel=1e-6)


def test_reward_is_batched():
    q = jnp.zeros((4, 3))
    goal = jnp.ones((4, 3)) * 0.1
    r, _ = tracking_reward(q, goal, -jnp.ones((4, 3)), jnp.ones((4, 3)), RewardWeights())
    np.testing.assert_allclose(np.asarray(r), -1.5 * np.ones(4), rtol=1e-6)


@pytest.mark.parametrize(
    "override, message",
    [
        ({"scale_range": [0.5, 2.5]}, "env.scale_range"),
        ({"scale_range": [0.0, 1.0]}, "env.scale_range"),
        ({"actuated": "left"}, "actuated"),
        ({"torque_limit": 0.0}, "env.torque_limit"),
        ({"torque_limit": -5.0}, "env.torque_limit"),
        ({"user": {"torque_limit_range": [0.0, 10.0]}}, "user.torque_limit_range"),
        ({"desired_sett": "desired"}, "desired_sett"),
    ],
)
def test_bad_env_config_fails_with_named_field(override, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(EnvConfig, override, source="test.toml")


def test_unknown_pattern_set_fails_at_construction(tmp_path):
    from exojax.sim.env import ExoGaitEnv

    with pytest.raises((FileNotFoundError, ValueError), match="no_such_set"):
        ExoGaitEnv(EnvConfig(desired_set=str(tmp_path / "no_such_set")))


@pytest.mark.parametrize(
    "cfg, message",
    [
        ({"torque_limit": 300.0}, "model.exo_torque_limit"),
        ({"user": {"torque_limit_range": [40.0, 200.0]}}, "model.user_torque_limit"),
    ],
)
def test_limits_beyond_the_models_actuators_fail_at_construction(cfg, message):
    """A limit the MJCF would clip silently is refused, naming both settings."""
    from exojax.sim.env import ExoGaitEnv

    with pytest.raises(ValueError, match=message):
        ExoGaitEnv(from_dict(EnvConfig, cfg, source="test.toml"))
