"""The native-MuJoCo twin env: same reset state, reward, desired derivatives; deterministic."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import gait
from exojax.eval import native_rollout as N
from exojax.eval import protocol as P
from exojax.eval.desired import lookup_acceleration
from exojax.eval.rollout import episode_keys, specs_of
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig
from exojax.sim.model import build_model
from exojax.sim.native import NativeExoGaitEnv, reset_noise, tracking_reward_np
from exojax.sim.reward import RewardWeights, tracking_reward


@pytest.fixture(scope="module")
def envs():
    cfg = EnvConfig()
    model = build_model(cfg.model)
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=3, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=(0.5, 1.2), repetitions=1)
    return (ExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline),
            NativeExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline), prot)


def test_native_reset_reproduces_the_mjx_start(envs):
    env, native, prot = envs
    specs = specs_of(prot)
    keys = episode_keys(11, len(prot))
    states = jax.jit(jax.vmap(env.reset_to))(jax.tree_util.tree_map(jnp.asarray, specs), keys)
    assert native.observation_layout == env.observation_layout
    for i in range(len(prot)):
        spec = jax.tree_util.tree_map(lambda x, i=i: x[i], specs)
        obs = native.reset_to(spec, *reset_noise(keys[i], env.config))
        np.testing.assert_allclose(native.data.qpos, np.asarray(states.pipeline_state.qpos[i]), atol=2e-5)
        np.testing.assert_allclose(native.data.qvel, np.asarray(states.pipeline_state.qvel[i]), atol=2e-5)
        np.testing.assert_allclose(obs, np.asarray(states.obs[i]), atol=2e-5)


def test_native_reward_is_the_paper_reward():
    rng = np.random.default_rng(0)
    q, qd = rng.normal(0, 0.5, (2, 3))
    lo, hi = -np.abs(rng.normal(0, 0.3, 3)), np.abs(rng.normal(0, 0.3, 3))
    w = RewardWeights(w_tracking=5.0, w_band=1.0, joint_weights=(1.0, 0.5, 2.0), band=np.deg2rad(20.0))
    r, parts = tracking_reward(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(lo), jnp.asarray(hi), w)
    r_np, track, band = tracking_reward_np(q, qd, lo, hi, w_tracking=5.0, w_band=1.0, joint_weights=(1.0, 0.5, 2.0),
                                           band=np.deg2rad(20.0))
    assert r_np == pytest.approx(float(r), rel=1e-5)
    assert track == pytest.approx(float(parts["reward_tracking"]), rel=1e-5)
    assert band == pytest.approx(float(parts["reward_band"]), rel=1e-5, abs=1e-7)


def test_desired_acceleration_is_the_derivative_of_the_velocity(envs):
    env, native, _ = envs
    table = env.desired
    phases = np.linspace(0.0, 1.0, 37)
    h = 1e-4
    for idx in range(table.n_patterns):
        acc = np.stack([np.asarray(lookup_acceleration(table, idx, p)) for p in phases])
        v_plus = np.stack([native.desired.lookup(idx, p + h)[1] for p in phases])
        v_minus = np.stack([native.desired.lookup(idx, p - h)[1] for p in phases])
        fd = (v_plus - v_minus) / (2 * h * float(table.stride_time[idx]))
        np.testing.assert_allclose(acc, fd, rtol=1e-3, atol=1e-2 * np.abs(fd).max())
        nat = np.stack([native.desired.acceleration(idx, p) for p in phases])
        np.testing.assert_allclose(acc, nat, rtol=1e-4, atol=1e-3)


def test_native_rollout_is_deterministic(envs):
    _, native, prot = envs
    keep = [0, 5]
    arrays = {k: np.asarray(v)[keep] for k, v in prot.__dict__.items() if isinstance(v, np.ndarray)}
    sub = P.Protocol(stage=prot.stage, patterns=prot.patterns, rows=[prot.rows[i] for i in keep], **arrays)
    a = N.run_protocol_native(native, sub, N.make("pd", native), seed=5)
    b = N.run_protocol_native(native, sub, N.make("pd", native), seed=5)
    for k in a.metrics:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k])
    assert np.array_equal(a.angle_deg, b.angle_deg, equal_nan=True)


def _mjx_vertical_grf(mx, dx, foot_geoms: dict) -> np.ndarray:
    """(r, l) vertical GRF (N) summed from MJX's own per-contact force decoding (mjx support.contact_force,
    world frame), signed as the force on the foot; each contact row that has constraint rows counts."""
    from mujoco.mjx._src.support import contact_force

    contact = dx._impl.contact
    out = np.zeros(2)
    for i in range(contact.geom.shape[0]):
        if int(contact.efc_address[i]) < 0:
            continue
        fz = float(contact_force(mx, dx, i, to_world_frame=True)[2])  # the force geom1 exerts on geom2
        g1, g2 = (int(g) for g in contact.geom[i])
        for k, side in enumerate(("r", "l")):
            out[k] += fz * ((g2 in foot_geoms[side]) - (g1 in foot_geoms[side]))
    return out


def test_foot_force_observation_is_the_grf_in_body_weights():
    """`obs.foot_force`: the last two entries are the feet's vertical GRF / body weight (r, l): in MJX,
    the sum of MJX's own contact forces on the foot spheres at states of a native rollout (their
    instantaneous values differ between the engines' solvers under stiff contact: tests/test_model.py
    compares MJX and native GRF as means)."""
    from mujoco import mjx

    from exojax.sim.env_config import ObsConfig
    from exojax.sim.observation import observation_layout

    cfg = EnvConfig(obs=ObsConfig(phase=True, preview_steps=(1,), foot_force=True))
    layout = observation_layout(cfg)
    assert [e["name"] for e in layout[-2:]] == ["foot_r.vertical_grf", "foot_l.vertical_grf"]
    assert len(layout) == len(observation_layout(EnvConfig(obs=ObsConfig(phase=True, preview_steps=(1,))))) + 2
    model = build_model(cfg.model)
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    native = NativeExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    env = ExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=3, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=(1.0,), repetitions=1)
    spec = jax.tree_util.tree_map(lambda x: x[0], specs_of(prot))
    jspec = jax.tree_util.tree_map(jnp.asarray, spec)
    native.reset_to(spec)
    forward = jax.jit(mjx.forward)
    info = {"qacc": jnp.zeros(3), "stride_time": env.desired.stride_time[int(spec.desired_index)]}
    loads, checked = [], 0
    for k in range(60):
        obs, _, done, _ = native.step(np.zeros(3))
        loads.append(obs[-2:].sum())
        if k % 6 == 5:  # the MJX observation of the same physics state
            dx = forward(env.mjx_model, mjx.put_data(env.mj_model, native.data))
            obs_mjx = np.asarray(env._observe(dx, jspec, info, jnp.float32(0.0)))
            want = _mjx_vertical_grf(env.mjx_model, dx, model.foot_geoms) / model.body_weight
            np.testing.assert_allclose(obs_mjx[-2:], want, rtol=1e-4, atol=1e-5)
            checked += int(want.max() > 0.1)
        if done:
            break
    assert checked >= 3  # the feet carried load at the compared states
    # The feet carry what the harness does not (40 % support), on average over the steps.
    assert 0.5 < np.mean(loads) < 0.75, np.mean(loads)
