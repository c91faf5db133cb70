"""The exoskeleton gait env on the real model and data: layout, draws, time, physics authority.

MJX compiles are the cost here (tens of seconds each), so the module shares one env and one
compiled `vmap(step)` / `vmap(reset_to)` across tests.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import gait
from exojax.agents.wrappers import AutoResetWrapper
from exojax.sim.env import EpisodeSpec, ExoGaitEnv
from exojax.sim.env_config import EnvConfig, ObsConfig
from exojax.sim.observation import PER_JOINT, observation_layout

N_ENVS = 64


@pytest.fixture(scope="module")
def env():
    return ExoGaitEnv(EnvConfig())


@pytest.fixture(scope="module")
def compiled(env):
    """The auto-reset env (as training runs it), compiled once for every test of the module: its step
    is the env's step on every env whose episode goes on, so the plain-env checks read it too."""
    wrapped = AutoResetWrapper(env)
    traces = {"step": 0}

    def counted_step(state, action):
        traces["step"] += 1
        return wrapped.step(state, action)

    return {
        "reset": jax.jit(jax.vmap(wrapped.reset)),
        "reset_to": jax.jit(jax.vmap(lambda spec, key: wrapped._add_keys(env.reset_to(spec, key), key))),
        "step": jax.jit(jax.vmap(counted_step)),
        "traces": traces,
    }


def _pd_action(env, obs, kp=2400.0, kd=10.0):
    """A plain joint-space PD on the error, from the observation (torque / limit)."""
    names = [e["name"] for e in env.observation_layout]
    err = obs[..., [i for i, n in enumerate(names) if n.endswith(".error")]]
    vel = obs[..., [i for i, n in enumerate(names) if n.endswith(".velocity") and "exo" not in n]]
    return jnp.clip((kp * err - kd * vel) / env.config.torque_limit, -1.0, 1.0)


def test_observation_matches_documented_layout(env):
    layout = observation_layout(env.config)
    assert env.observation_size == len(layout) == 3 * len(PER_JOINT)
    assert env.action_size == 3
    names = [e["name"] for e in layout]
    assert names[:7] == [f"hip_r.{f}" for f, _ in PER_JOINT]
    assert names[-1] == "ankle_r.goal"
    state = env.reset(jax.random.PRNGKey(0))
    obs = np.asarray(state.obs)
    assert obs.shape == (env.observation_size,)
    # error = goal - angle, column by column
    for j in ("hip_r", "knee_r", "ankle_r"):
        i = {n: k for k, n in enumerate(names)}
        assert obs[i[f"{j}.error"]] == pytest.approx(obs[i[f"{j}.goal"]] - obs[i[f"{j}.angle"]], abs=1e-6)


def test_extended_layouts_have_documented_sizes():
    both = EnvConfig(actuated="both", obs=ObsConfig(phase=True, preview_steps=(1, 5)))
    assert len(observation_layout(both)) == 6 * 7 + 2 + 2 * 6
    other = EnvConfig(obs=ObsConfig(other_leg=True))
    assert len(observation_layout(other)) == 21 + 6


def test_reset_draws_are_keyed_and_cover_all_patterns(env):
    s1 = env.sample_spec(jax.random.PRNGKey(3))
    s2 = env.sample_spec(jax.random.PRNGKey(3))
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(a == b), s1, s2))
    specs = jax.vmap(env.sample_spec)(jax.random.split(jax.random.PRNGKey(4), 4000))
    assert set(np.asarray(specs.desired_index)) == set(range(len(env.desired_set)))
    assert set(np.asarray(specs.baseline_index)) == set(range(len(env.baseline_set)))
    lo, hi = env.config.scale_range
    scales = np.asarray(specs.desired_scale)
    assert scales.min() >= lo and scales.max() <= hi and scales.std() > 0.1
    assert len(np.unique(np.asarray(specs.kp))) > 3000


def test_step_is_traced_once_and_stays_finite_over_300_steps(env, compiled):
    states = compiled["reset"](jax.random.split(jax.random.PRNGKey(1), N_ENVS))
    rng = np.random.default_rng(0)
    for _ in range(300):
        action = jnp.asarray(rng.uniform(-1, 1, (N_ENVS, env.action_size)), jnp.float32)
        states = compiled["step"](states, action)
    assert compiled["traces"]["step"] == 1  # 300 calls, one trace
    assert np.isfinite(np.asarray(states.obs)).all()
    assert np.isfinite(np.asarray(states.reward)).all()


def _spec(env, desired_index, baseline_index, n, scale=1.0, bscale=1.0):
    def f(v, dt=jnp.float32):
        return jnp.full((n,), v, dt)

    u = env.config.user
    return EpisodeSpec(
        desired_index=f(desired_index, jnp.int32),
        desired_scale=f(scale),
        baseline_index=f(baseline_index, jnp.int32),
        baseline_scale=f(bscale),
        kp=f(sum(u.kp_range) / 2),
        kd=f(sum(u.kd_range) / 2),
        user_torque_limit=f(sum(u.torque_limit_range) / 2),
    )


def test_episode_length_follows_stride_time_and_truncates(env, compiled):
    idx = int(np.argmax(env.desired_set.stride_time_s))
    n_steps = int(round(env.desired_set.stride_time_s[idx] / env.control_dt))
    assert env.episode_lengths[idx] == n_steps
    states = compiled["reset_to"](_spec(env, idx, 0, N_ENVS), jax.random.split(jax.random.PRNGKey(2), N_ENVS))
    dones, truncs = [], []
    for _ in range(n_steps):
        states = compiled["step"](states, jnp.zeros((N_ENVS, env.action_size)))
        dones.append(np.asarray(states.done))
        truncs.append(np.asarray(states.info["truncation"]))
    dones, truncs = np.stack(dones), np.stack(truncs)
    assert (dones[:-1] == 0).all() and (dones[-1] == 1).all()
    assert (truncs[-1] == 1).all() and (np.asarray(states.metrics["failure"]) == 0).all()


def test_exo_has_authority_over_the_user(env, compiled):
    """Zero exo torque: the leg follows (roughly) the baseline. A PD exo: it follows the desired."""
    n = N_ENVS  # the shape the other tests compiled for: no recompile
    d_idx = [i for i, p in enumerate(env.desired_set) if p.speed_class == "natural"][0]
    keys = jax.random.split(jax.random.PRNGKey(5), n)
    length = int(env.episode_lengths[d_idx])
    results = {}
    for name in ("zero", "pd"):
        states = compiled["reset_to"](_spec(env, d_idx, 0, n), keys)
        q_hist, err = [], []
        for _ in range(length):
            a = jnp.zeros((n, 3)) if name == "zero" else _pd_action(env, states.obs)
            states = compiled["step"](states, a)
            names = [e["name"] for e in env.observation_layout]
            obs = states.info["final_obs"]  # the episode's own last observation (obs is the next episode's)
            q_hist.append(np.asarray(obs[:, [names.index(f"{j}_r.angle") for j in ("hip", "knee", "ankle")]]))
            err.append([float(states.metrics[f"abs_err_{j}_deg"].mean()) for j in ("hip", "knee", "ankle")])
        phase = np.arange(1, length + 1) * env.control_dt / env.desired_set.stride_time_s[d_idx]
        qb = np.stack([np.asarray(gait.lookup(env.baseline, 0, p)[0]) for p in phase])
        base_err = np.rad2deg(np.abs(np.stack(q_hist) - qb[:, None, :])).mean(axis=(0, 1))
        results[name] = (np.asarray(err).mean(axis=0), base_err)
    zero_des, zero_base = results["zero"]
    pd_des, pd_base = results["pd"]
    # Alone, the user is nearer their own baseline than the desired pattern...
    assert zero_base.mean() < zero_des.mean()
    # ...and the exo pulls the leg onto the desired pattern: much closer on every joint.
    assert (pd_des < 0.5 * zero_des).all(), (pd_des, zero_des)
    assert pd_des.mean() < 5.0


def test_autoreset_resets_only_finished_envs(env, compiled):
    """Envs with different episode lengths: each restarts exactly when its own cycle ends."""
    n = N_ENVS  # the compiled batch: short and long cycles alternate
    short = int(np.argmin(env.desired_set.stride_time_s))
    long_ = int(np.argmax(env.desired_set.stride_time_s))
    idx = np.tile([short, long_], n // 2)
    spec = EpisodeSpec(
        desired_index=jnp.asarray(idx, jnp.int32),
        desired_scale=jnp.ones(n),
        baseline_index=jnp.zeros(n, jnp.int32),
        baseline_scale=jnp.ones(n),
        kp=jnp.full(n, 200.0),
        kd=jnp.full(n, 10.0),
        user_torque_limit=jnp.full(n, 80.0),
    )
    states = compiled["reset_to"](spec, jax.random.split(jax.random.PRNGKey(7), n))
    n_short = int(env.episode_lengths[short])
    for _ in range(n_short):
        states = compiled["step"](states, jnp.zeros((n, 3)))
    is_short = idx == short
    done = np.asarray(states.done)
    assert (done[is_short] == 1.0).all() and (done[~is_short] == 0.0).all()
    steps = np.asarray(states.info["step"])
    assert (steps[is_short] == 0).all() and (steps[~is_short] == n_short).all()
    # The finished envs keep their last observation for bootstrapping; the others equal obs.
    final = np.asarray(states.info["final_obs"])
    obs = np.asarray(states.obs)
    np.testing.assert_array_equal(final[~is_short], obs[~is_short])
    assert not np.allclose(final[is_short], obs[is_short])
    assert (np.asarray(states.info["episode"]["length"])[is_short] == n_short).all()
