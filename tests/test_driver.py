"""The physics-rate impedance driver (env.drive = "impedance"): config, law by hand, twins, baselines."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import gait
from exojax.eval import controllers as C
from exojax.eval import native_rollout as N
from exojax.eval import protocol as P
from exojax.eval.rollout import run_specs, specs_of
from exojax.experiment import action_expos, action_names, action_scales
from exojax.sim import driver
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import DriverConfig, EnvConfig, UserConfig
from exojax.sim.model import ModelConfig, build_model
from exojax.sim.native import NativeExoGaitEnv

KP, KD = (20000.0, 15000.0, 10000.0), (100.0, 80.0, 60.0)


def _cfg(**driver) -> EnvConfig:
    return EnvConfig(drive="impedance", driver=DriverConfig(kp=KP, kd=KD, **driver))


def test_bad_driver_and_timing_settings_name_the_key():
    with pytest.raises(ValueError, match="driver.kp"):
        DriverConfig(kp=(1.0, -2.0, 3.0))
    with pytest.raises(ValueError, match="driver.kd"):
        DriverConfig(kd=(1.0, 2.0))
    with pytest.raises(ValueError, match="driver.offset_range_deg"):
        DriverConfig(offset_range_deg=0.0)
    with pytest.raises(ValueError, match="driver.offset_range_deg"):
        DriverConfig(offset_range_deg=(0.5, 0.5, 50.0))
    with pytest.raises(ValueError, match="driver.torque_range"):
        DriverConfig(torque_range=-5.0)
    with pytest.raises(ValueError, match="driver.action"):
        DriverConfig(action="position")
    with pytest.raises(ValueError, match="driver.ct_wn"):
        DriverConfig(ct_wn=(100.0, 0.0, 100.0))
    with pytest.raises(ValueError, match="control_dt .* physics_dt"):
        ModelConfig(physics_dt=0.003)
    # The user's torque is held for whole physics steps: 5 ms is no multiple of 2 ms.
    with pytest.raises(ValueError, match="env.user.update_dt = 0.005 must be a whole multiple of env.model.physics_dt"):
        EnvConfig(model=ModelConfig(physics_dt=0.002))
    with pytest.raises(ValueError, match="env.model.control_dt"):
        EnvConfig(user=UserConfig(update_dt=0.004), model=ModelConfig(physics_dt=0.002))
    with pytest.raises(ValueError, match="env.drive"):
        EnvConfig(drive="position")
    EnvConfig(user=UserConfig(update_dt=0.01), model=ModelConfig(physics_dt=0.002))  # fine


def test_split_action_maps_to_offsets_and_torques_by_hand():
    a = np.array([0.5, -1.0, 2.0, 0.25, -0.5, 0.0])
    off, tau = driver.split_action(a[:3], _cfg(action="offset", offset_range_deg=4.0), np)
    np.testing.assert_allclose(off, np.deg2rad([2.0, -4.0, 4.0]))  # clipped to [-1, 1] first
    np.testing.assert_array_equal(tau, 0.0)
    off, tau = driver.split_action(a[:3], _cfg(action="torque", torque_range=40.0), np)
    np.testing.assert_array_equal(off, 0.0)
    np.testing.assert_allclose(tau, [20.0, -40.0, 40.0])
    off, tau = driver.split_action(a, _cfg(action="offset+torque", offset_range_deg=4.0, torque_range=40.0), np)
    np.testing.assert_allclose(off, np.deg2rad([2.0, -4.0, 4.0]))
    np.testing.assert_allclose(tau, [10.0, -20.0, 0.0])
    both = _cfg(action="offset+torque", offset_range_deg=5.0)
    assert action_names(both) == [f"exo_{j}_r.{k}" for k in ("offset", "torque") for j in ("hip", "knee", "ankle")]
    scales, unit = action_scales(both)
    assert scales == [np.deg2rad(5.0)] * 3 + [50.0] * 3 and "rad" in unit and "N m" in unit
    assert ExoGaitEnv(both).action_size == 6
    # Per joint: the ankle left to the driver alone (range 0), both legs tiled hip, knee, ankle.
    per = _cfg(action="offset", offset_range_deg=(1.0, 2.0, 0.0))
    off, _ = driver.split_action(a[:3], per, np)
    np.testing.assert_allclose(off, np.deg2rad([0.5, -2.0, 0.0]))
    assert action_scales(per)[0] == list(np.deg2rad([1.0, 2.0, 0.0]))
    # The expo curve: full range at +-1, slope 1 - e at 0.
    bent = _cfg(action="offset", offset_range_deg=2.0, action_expo=0.75)
    off, _ = driver.split_action(np.array([0.5, -1.0, 0.1]), bent, np)
    np.testing.assert_allclose(off, np.deg2rad(2.0) * np.array([0.25 * 0.5 + 0.75 * 0.125, -1.0, 0.025 + 0.00075]))
    with pytest.raises(ValueError, match="driver.action_expo"):
        DriverConfig(action_expo=1.0)
    with pytest.raises(ValueError, match="driver.action_expo"):
        DriverConfig(action_expo=(0.5, 0.5))
    # One curve per joint, tiled over the offsets and the torques of both legs.
    mixed = dataclasses.replace(_cfg(action="offset+torque", offset_range_deg=2.0, torque_range=10.0,
                                     action_expo=(0.0, 0.5, 0.9)), actuated="both")
    x = np.full(12, 0.5)
    off, ff = driver.split_action(x, mixed, np)
    bend = np.array([0.5, 0.25 + 0.0625, 0.05 + 0.1125] * 2)
    np.testing.assert_allclose(off, np.deg2rad(2.0) * bend)
    np.testing.assert_allclose(ff, 10.0 * bend)
    assert action_expos(mixed) == [0.0, 0.5, 0.9] * 4
    # Per-joint ranges: the offsets (rad) of both legs, then their torques (N m), as the action vector.
    ranged = DriverConfig(action="offset+torque", offset_range_deg=(1.0, 2.0, 3.0), torque_range=(10.0, 20.0, 30.0))
    assert ranged.scale_per_action(2) == tuple(np.deg2rad([1.0, 2.0, 3.0] * 2)) + (10.0, 20.0, 30.0) * 2
    off, ff = driver.split_action(np.ones(12), dataclasses.replace(mixed, driver=ranged), np)
    np.testing.assert_allclose(off, np.deg2rad([1.0, 2.0, 3.0] * 2))
    np.testing.assert_allclose(ff, [10.0, 20.0, 30.0] * 2)
    two = dataclasses.replace(per, actuated="both")
    off, _ = driver.split_action(a, two, np)
    np.testing.assert_allclose(off, np.deg2rad([0.5, -2.0, 0.0, 0.25, -1.0, 0.0]))


@pytest.fixture(scope="module")
def one_step():
    """One control step of one physics step (10 ms) from a reset, MJX and native, fixed pelvis."""
    out = {}
    for damping in ("implicit", "explicit"):
        cfg = dataclasses.replace(
            _cfg(action="offset+torque", damping=damping, offset_range_deg=2.0, torque_range=30.0),
            model=ModelConfig(pelvis="fixed", physics_dt=0.01), user=UserConfig(update_dt=0.01))
        env = ExoGaitEnv(cfg)
        spec = env.sample_spec(jax.random.PRNGKey(3))
        s0 = env.reset_to(spec, jax.random.PRNGKey(4))
        action = jnp.array([0.3, -0.6, 0.9, -0.2, 0.4, 1.0])
        s1 = jax.jit(env.step)(s0, action)
        out[damping] = (env, spec, s0, s1, np.asarray(action))
    return out


@pytest.mark.parametrize("damping", ["implicit", "explicit"])
def test_driver_torque_is_the_law_by_hand(one_step, damping):
    env, spec, s0, s1, action = one_step[damping]
    d0 = s0.pipeline_state
    q0 = np.asarray(d0.qpos[env._q_aff], np.float64)
    v0 = np.asarray(d0.qvel[env._v_aff], np.float64)
    q_goal, v_goal = (np.asarray(x, np.float64)
                      for x in env._tracked_goal(spec, env.physics_dt / s0.info["stride_time"]))
    off = np.deg2rad(2.0) * action[:3]
    tau_ff = 30.0 * action[3:]
    want = np.clip(np.asarray(KP) * (q_goal + off - q0) + np.asarray(KD) * (v_goal - v0) + tau_ff, -220.0, 220.0)
    # actuator_force after a step is the force of that step (computed at its start state).
    got = np.asarray(s1.pipeline_state.actuator_force[env._exo_act], np.float64)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-2)
    assert np.abs(want).max() > 5.0  # the check is not trivially zero


def test_implicit_damping_lives_in_the_actuator_and_torque_drive_is_untouched():
    cfg = _cfg(damping="implicit")
    model = build_model(cfg.model)
    env = ExoGaitEnv(cfg, model=model)
    exo = np.asarray(env._exo_act)
    np.testing.assert_allclose(env.mj_model.actuator_biasprm[exo, 2], -np.asarray(KD))
    assert not env.mj_model.actuator_ctrllimited[exo].any()
    np.testing.assert_array_equal(model.mj_model.actuator_biasprm[exo], 0.0)  # the shared model is not changed
    assert ExoGaitEnv(EnvConfig(), model=model).mj_model is model.mj_model
    assert ExoGaitEnv(_cfg(damping="explicit"), model=model).mj_model is model.mj_model


def test_user_torque_is_held_for_update_dt():
    """update_dt = control_dt: the user's torque over both 5 ms physics steps is the one of the start state."""
    cfg = EnvConfig(model=ModelConfig(pelvis="fixed"), user=UserConfig(update_dt=0.01))
    env = ExoGaitEnv(cfg)
    spec = env.sample_spec(jax.random.PRNGKey(8))
    s0 = env.reset_to(spec, jax.random.PRNGKey(9))
    s1 = jax.jit(env.step)(s0, jnp.zeros(3))
    tgt_b, _, vtgt_b, _ = (np.asarray(x, np.float64) for x in env._user_targets(spec, 0.0))
    d0 = s0.pipeline_state
    q0, v0 = np.asarray(d0.qpos[env._q_aff], np.float64), np.asarray(d0.qvel[env._v_aff], np.float64)
    lim = float(spec.user_torque_limit)
    want = np.clip(float(spec.kp) * (tgt_b - q0) + float(spec.kd) * (vtgt_b - v0), -lim, lim)
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.actuator_force[env._user_aff]), want, rtol=1e-4, atol=1e-3)
    # With the 5 ms default the second physics step recomputes it from the moved state.
    env5 = ExoGaitEnv(dataclasses.replace(cfg, user=UserConfig()))
    s1b = jax.jit(env5.step)(env5.reset_to(spec, jax.random.PRNGKey(9)), jnp.zeros(3))
    assert np.abs(np.asarray(s1b.pipeline_state.actuator_force[env._user_aff]) - want).max() > 1e-3


def test_baselines_on_the_impedance_drive():
    cfg = _cfg()
    assert C.env_config_for("zero", cfg).drive == "torque"
    assert C.env_config_for("pd", cfg).driver.feedback == "pd"
    assert C.env_config_for("computed-torque", cfg).driver.feedback == "computed-torque"
    oracle = C.env_config_for("oracle", EnvConfig())  # the oracle always runs on the driver
    assert oracle.drive == "impedance" and oracle.driver.feedback == "oracle"
    assert C.env_config_for("computed-torque", EnvConfig()) == EnvConfig()  # control-rate CT on the torque drive
    model = build_model(cfg.model)
    with pytest.raises(ValueError, match="oracle"):
        C.make("oracle", ExoGaitEnv(EnvConfig(), model=model))
    with pytest.raises(ValueError, match="feedback"):
        C.make("computed-torque", ExoGaitEnv(cfg, model=model))  # built without env_config_for
    with pytest.raises(ValueError, match="MJX-only"):
        NativeExoGaitEnv(C.env_config_for("oracle", cfg), model=model)


@pytest.fixture(scope="module")
def protocol_setup():
    """A few Stage 1 episodes on the driver at its tuned gains and 1 ms physics steps."""
    cfg = EnvConfig(drive="impedance", driver=DriverConfig(action="offset+torque"), model=ModelConfig(physics_dt=0.001))
    model = build_model(cfg.model)
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=5, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=(0.6, 1.2), repetitions=1)
    keep = [0, 3, 6, 9]
    arrays = {k: np.asarray(v)[keep] for k, v in prot.__dict__.items() if isinstance(v, np.ndarray)}
    prot = P.Protocol(stage=prot.stage, patterns=prot.patterns, rows=[prot.rows[i] for i in keep], **arrays)
    return cfg, model, pats, baseline, prot


def test_native_twin_runs_the_same_driver(protocol_setup):
    """A fixed non-zero command on the driver: native MuJoCo (float64) follows MJX (float32)."""
    cfg, model, pats, baseline, prot = protocol_setup
    env = ExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    native = NativeExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    action = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.2])
    ctrl = C.Controller("const", lambda p, obs, state: jnp.asarray(action, obs.dtype), {})
    mjx_res = run_specs(env, ctrl, specs_of(prot), seed=2)
    nat_res = N.run_protocol_native(native, prot, lambda obs, e: action, seed=2)
    for j in ("hip", "knee", "ankle"):
        m, n = mjx_res.metrics[f"mae_{j}_deg"], nat_res.metrics[f"mae_{j}_deg"]
        np.testing.assert_allclose(n, m, atol=0.1, err_msg=j)
    assert np.nanmax(np.abs(nat_res.angle_deg - mjx_res.angle_deg)) < 0.5
    assert nat_res.metrics["failure"].sum() == 0 and mjx_res.metrics["failure"].sum() == 0
    # The driver tracks: far better than the user alone (~7-15 deg MAE).
    assert max(mjx_res.metrics[f"mae_{j}_deg"].mean() for j in ("hip", "knee", "ankle")) < 3.0


@pytest.mark.slow  # minutes of compile and rollouts; -m slow runs it
def test_physics_rate_computed_torque_tracks_without_contact():
    """Fixed pelvis (no floor): computed torque and the oracle track to a fraction of a degree;
    the oracle's torque differs from computed torque's by the user's torque it anticipates."""
    cfg = EnvConfig(drive="impedance", model=ModelConfig(physics_dt=0.001, pelvis="fixed"))
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=5, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=(1.0,), repetitions=1)
    res = {}
    for name in ("computed-torque", "oracle"):
        env = ExoGaitEnv(C.env_config_for(name, cfg), desired=pats, baseline=baseline)
        res[name] = run_specs(env, C.make(name, env), specs_of(prot), seed=2)
        assert res[name].metrics["failure"].sum() == 0
        for j in ("hip", "knee", "ankle"):
            assert res[name].metrics[f"mae_{j}_deg"].mean() < 0.25, (name, j)
    diff = np.nanmax(np.abs(res["oracle"].exo_torque - res["computed-torque"].exo_torque))
    assert diff > 1.0, diff
