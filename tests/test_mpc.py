"""Sampling MPC on the simulator (`exojax.eval.mpc`): settings, the plan it picks by hand, refusals."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from eval_helpers import write_pd_policy

from exojax import gait
from exojax.config import ConfigError
from exojax.eval import controllers as C
from exojax.eval import mpc
from exojax.eval import native_rollout as N
from exojax.eval import protocol as P
from exojax.eval.cli import _mpc_settings
from exojax.eval.rollout import run_specs, specs_of
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig
from exojax.sim.model import build_model
from exojax.sim.native import NativeExoGaitEnv


def test_bad_settings_name_the_field():
    for kwargs, field in (({"horizon": 0}, "horizon"), ({"samples": 0}, "samples"),
                          ({"horizon": 6, "knots": 4}, "knots"), ({"sigma": -0.1}, "sigma"),
                          ({"sigma": float("nan")}, "sigma")):
        with pytest.raises(ConfigError, match=f"mpc {field}"):
            mpc.Settings(**kwargs)
    assert _mpc_settings("8,16,2,0.25", "mpc") == mpc.Settings(8, 16, 2, 0.25)
    # Episodes per compiled call: 1,280 envs at most, whatever the sample count.
    assert mpc.Settings().batch_episodes == 40 and mpc.Settings(samples=64).batch_episodes == 20
    assert mpc.Settings(samples=5000).batch_episodes == 1
    assert _mpc_settings(None, "pd") is None
    with pytest.raises(ConfigError, match="--controller mpc only"):
        _mpc_settings("8,16,2,0.25", "pd")
    with pytest.raises(ConfigError, match="HORIZON,SAMPLES,KNOTS,SIGMA"):
        _mpc_settings("8,16", "mpc")
    with pytest.raises(ConfigError, match="4 comma-separated"):
        _mpc_settings("8,16,2,0.2,1", "mpc")


@pytest.fixture(scope="module")
def driver_episode():
    """One Stage 1 episode on the impedance driver (default 5 ms physics steps)."""
    cfg = EnvConfig(drive="impedance")
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=3, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=(1.0,), repetitions=1)
    specs = jax.tree_util.tree_map(lambda x: np.asarray(x)[:1], specs_of(prot))
    env = ExoGaitEnv(cfg, model=build_model(cfg.model), desired=pats, baseline=baseline)
    return env, specs


def test_one_sample_is_the_driver_alone(driver_episode):
    """With sequence 0 only, the planner applies the nominal: bitwise the driver with zero action."""
    env, specs = driver_episode
    plan = C.mpc(env, mpc.Settings(horizon=2, samples=1, knots=1, sigma=0.5))
    got = run_specs(env, plan, specs, seed=1, length=4)
    want = run_specs(env, C.make("pd", env), specs, seed=1, length=4)
    for k, v in want.metrics.items():
        np.testing.assert_array_equal(got.metrics[k], v, err_msg=k)


def test_one_sample_around_a_policy_is_the_policy(driver_episode, tmp_path):
    """Around an exported policy the nominal is that policy at every planned step: one sample, the policy alone."""
    env, specs = driver_episode
    folder = write_pd_policy(tmp_path / "policy", env.observation_layout)
    plan = C.make("mpc", env, policy_dir=folder, mpc_settings=mpc.Settings(horizon=2, samples=1, knots=1, sigma=0.5))
    got = run_specs(env, plan, specs, seed=1, length=4)
    want = run_specs(env, C.policy(env, folder), specs, seed=1, length=4)
    for k, v in want.metrics.items():
        np.testing.assert_array_equal(got.metrics[k], v, err_msg=k)
    assert np.abs(want.exo_torque).max() > 0


def test_the_plan_with_the_highest_return_is_applied(driver_episode):
    """The first action of the best sampled plan, against every plan rolled out by hand."""
    env, specs = driver_episode
    s = mpc.Settings(horizon=4, samples=5, knots=2, sigma=0.8)
    plan = C.mpc(env, s)
    spec = jax.tree_util.tree_map(lambda x: x[0], specs)
    state = env.reset_to(spec, jax.random.PRNGKey(4))
    action = np.asarray(jax.jit(plan.fn)(plan.params, state.obs, state))
    key = jax.random.fold_in(jax.random.fold_in(state.info["rng"], mpc.MPC_KEY), state.info["step"])
    pieces = np.array(s.sigma * jax.random.normal(key, (s.samples, s.knots, env.action_size)))
    pieces[0] = 0.0
    eps = np.repeat(pieces, s.horizon // s.knots, axis=1)
    step = jax.jit(env.step)
    totals = []
    for e in eps:  # each plan's summed reward, one env step at a time
        st, total = state, 0.0
        for a in e:
            st = step(st, jnp.clip(jnp.asarray(a), -1.0, 1.0))
            total += float(st.reward)
        totals.append(total)
    best = int(np.argmax(totals))
    assert best != 0 and len(set(np.round(totals, 4))) == s.samples  # a real choice among distinct plans
    np.testing.assert_allclose(action, np.clip(eps[best, 0], -1.0, 1.0), rtol=0, atol=1e-6)


def test_refusals_name_the_cause(driver_episode):
    env, _ = driver_episode
    torque = ExoGaitEnv(EnvConfig(), model=env.model)
    with pytest.raises(ConfigError, match="torque drive"):
        C.make("mpc", torque)
    native = NativeExoGaitEnv(EnvConfig(drive="impedance"), model=env.model)
    with pytest.raises(ConfigError, match="--engine mjx"):
        N.make("mpc", native)
