"""Desired-pattern augmentation: blends and offsets are the patterns they claim to be.

Only the env's pure pattern functions run here (no physics compile): the goals, velocities,
stride time, episode length and reward band of an augmented spec against the same numbers
computed by hand from the plain patterns.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax.config import ConfigError, from_dict
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import AugmentConfig, EnvConfig


@pytest.fixture(scope="module")
def envs():
    plain = ExoGaitEnv(EnvConfig())
    aug = ExoGaitEnv(EnvConfig(augment=AugmentConfig(probability=0.5, offset_deg=8.0)))
    return plain, aug


def _spec(env, a, b, w, offset_deg):
    spec = env.sample_spec(jax.random.PRNGKey(0))
    return spec.replace(desired_index=jnp.int32(a), desired_scale=jnp.float32(0.8),
                        blend_index=jnp.int32(b), blend_weight=jnp.float32(w),
                        offset=jnp.deg2rad(jnp.asarray(offset_deg, jnp.float32)))


def test_off_by_default_and_draws_unchanged(envs):
    plain, aug = envs
    key = jax.random.PRNGKey(3)
    s0, s1 = plain.sample_spec(key), aug.sample_spec(key)
    assert s0.blend_weight is None and s0.offset is None
    for f in ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit"):
        assert np.array_equal(np.asarray(getattr(s0, f)), np.asarray(getattr(s1, f))), f


def test_draw_statistics(envs):
    _, aug = envs
    specs = jax.vmap(aug.sample_spec)(jax.random.split(jax.random.PRNGKey(1), 4000))
    w, off = np.asarray(specs.blend_weight), np.rad2deg(np.asarray(specs.offset))
    on = (w > 0) | np.any(off != 0, axis=1)
    assert abs(on.mean() - 0.5) < 0.03  # probability 0.5
    assert np.all(off[~on] == 0) and np.all(w[~on] == 0)
    assert np.abs(off).max() <= 8.0 + 1e-4 and np.abs(off[on]).mean() == pytest.approx(4.0, abs=0.25)
    assert set(np.unique(np.asarray(specs.blend_index))) == set(range(len(aug.desired_set)))


def test_zero_blend_is_the_plain_pattern(envs):
    plain, aug = envs
    spec = _spec(aug, 4, 9, 0.0, [0.0, 0.0, 0.0])
    base = dataclasses.replace(spec, blend_index=None, blend_weight=None, offset=None)
    for phase in (0.0, 0.37, 0.81):
        q0, v0 = plain._tracked_goal(base, jnp.float32(phase))
        q1, v1 = aug._tracked_goal(spec, jnp.float32(phase))
        np.testing.assert_allclose(q1, q0, atol=1e-7)
        np.testing.assert_allclose(v1, v0, rtol=1e-5, atol=1e-6)
    assert int(aug._episode_length(spec)) == int(plain.episode_lengths[4])


def test_blend_and_offset_by_hand(envs):
    _, env = envs
    a, b, w, off = 0, 9, 0.25, np.array([5.0, -3.0, 2.0])  # very_slow_mean with fast_mean
    spec = _spec(env, a, b, w, off)
    ta, tb = env.desired_set.stride_time_s[a], env.desired_set.stride_time_s[b]
    t = (1 - w) * ta + w * tb
    assert float(env._stride_time(spec)) == pytest.approx(t, rel=1e-6)
    assert int(env._episode_length(spec)) == int(np.rint(t / env.control_dt))
    da = np.asarray(env.desired_set.angles_deg[a])
    db = np.asarray(env.desired_set.angles_deg[b])
    for k in (0, 25, 60):  # on the knots (seam drift below 1 deg is removed by the table)
        phase = jnp.float32(k / 100)
        q, v = env._tracked_goal(spec, phase)
        qa, va = env._tracked_goal(spec.replace(blend_weight=jnp.float32(0.0), offset=jnp.zeros(3)), phase)
        qb, vb = env._tracked_goal(spec.replace(desired_index=jnp.int32(b), blend_weight=jnp.float32(0.0),
                                                offset=jnp.zeros(3)), phase)
        np.testing.assert_allclose(q, (1 - w) * qa + w * qb + 0.8 * np.deg2rad(off), atol=1e-6)
        # d/dt of the blend at its own stride time: per-phase slopes blended, then / t.
        np.testing.assert_allclose(v, ((1 - w) * va * ta + w * vb * tb) / t, rtol=1e-4, atol=1e-5)
        raw = 0.8 * np.deg2rad((1 - w) * da[k] + w * db[k] + off)
        np.testing.assert_allclose(q, raw, atol=np.deg2rad(1.0))
    lo, hi = env._tracked_extremes(spec)
    qs = np.stack([np.asarray(env._tracked_goal(spec, jnp.float32(p))[0]) for p in np.linspace(0, 1, 400)])
    assert np.all(np.asarray(lo) <= qs.min(0) + 1e-6) and np.all(qs.max(0) <= np.asarray(hi) + 1e-6)
    assert np.all(qs.min(0) - np.asarray(lo) < np.deg2rad(3.0))  # a bound, but a close one


def test_config_validation():
    with pytest.raises(ConfigError, match="augment.probability"):
        from_dict(EnvConfig, {"augment": {"probability": 1.5}})
    with pytest.raises(ConfigError, match=r"augment\.offst_deg"):
        from_dict(EnvConfig, {"augment": {"offst_deg": 3.0}})
    assert not AugmentConfig(probability=0.5, blend=False).enabled
    assert AugmentConfig(probability=0.5).enabled
