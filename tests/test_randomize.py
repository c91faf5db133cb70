"""Domain randomisation (`env.randomize`): config, draws, model fields, delay lines, noise, native twin.

The behaviour checks share one compiled single-env step of the light model (fixed pelvis, no
contacts, no muscles) with randomisation on: every level lives in the episode spec, so one
program serves every case. The sim-to-sim check on the full model is `slow`.
"""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from exojax import gait
from exojax.config import ConfigError
from exojax.experiment import experiment_from_dict, load_experiment, to_toml
from exojax.sim import randomize as R
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig, RandomizeConfig
from exojax.sim.model import ModelConfig
from exojax.sim.native import NativeExoGaitEnv
from exojax.sim.observation import feature_indices

WIDE = RandomizeConfig(
    mass_scale_range=(0.8, 1.2), damping_scale_range=(0.5, 2.0), frictionloss_scale_range=(0.5, 2.0),
    armature_scale_range=(0.5, 1.5), floor_friction_scale_range=(0.6, 1.4), torque_scale_range=(0.8, 1.2),
    obs_latency_range=(0.0, 0.04), control_delay_range=(0.0, 0.02), angle_noise_deg_range=(0.0, 1.0),
    velocity_noise_deg_s_range=(0.0, 10.0), user_gain_scale_range=(1.0, 2.0), user_torque_scale_range=(1.0, 2.0))
LIGHT = ModelConfig(pelvis="fixed", contacts=False, muscles=False)


def _toml(text: str):
    import tomllib

    return experiment_from_dict(tomllib.loads("config_version = 1\n" + text), source="test.toml")


@pytest.mark.parametrize("key, value, words", [
    ("mass_scale_range", "[-0.5, 1.2]", "must lie in (0.0"),
    ("torque_scale_range", "[1.2, 0.8]", "low <= high"),
    ("damping_scale_range", "[0.5, nan]", "finite"),
    ("obs_latency_range", "[0.0, 0.015]", "whole multiple of env.model.control_dt"),
    ("control_delay_range", "[0.005, 0.02]", "whole multiple of env.model.control_dt"),
    ("angle_noise_deg_range", "[-1.0, 1.0]", "must lie in"),
])
def test_bad_randomize_settings_name_the_key(key, value, words):
    with pytest.raises(ConfigError) as err:
        _toml(f"[env.randomize]\n{key} = {value}\n")
    assert f"env.randomize.{key}" in str(err.value) and words in str(err.value), str(err.value)
    with pytest.raises(ValueError, match=f"env.randomize.{key}"):
        EnvConfig(randomize=RandomizeConfig(**{key: tuple(float(x) for x in value.strip("[]").split(","))}))


def test_off_by_default_and_round_trips_through_config_toml(tmp_path):
    assert not RandomizeConfig().enabled and not EnvConfig().randomize.enabled
    assert RandomizeConfig(torque_scale_range=(1.0, 1.1)).enabled
    cfg = dataclasses.replace(load_experiment("experiments/tiny.toml"), env=EnvConfig(randomize=WIDE, model=LIGHT))
    path = tmp_path / "config.toml"
    path.write_text(to_toml(cfg))
    assert "[env.randomize]" in path.read_text()
    assert load_experiment(path) == cfg
    assert cfg.env.delay_steps("obs_latency_range") == (0, 4)


def test_draws_cover_the_ranges_and_numpy_gives_the_same_numbers():
    cfg = EnvConfig(randomize=WIDE, model=LIGHT)
    n_bodies, n_act = 7, 3
    u = jax.vmap(lambda k: R.uniforms(k, n_bodies, n_act))(jax.random.split(jax.random.PRNGKey(0), 400))
    draws = jax.vmap(lambda x: R.draw(x, cfg, n_bodies, n_act, jnp))(u)
    for field, (lo, hi), unit in (("mass_scale", WIDE.mass_scale_range, 1.0),
                                  ("torque_scale", WIDE.torque_scale_range, 1.0),
                                  ("damping_scale", WIDE.damping_scale_range, 1.0),
                                  ("angle_noise", WIDE.angle_noise_deg_range, np.pi / 180)):
        x = np.asarray(getattr(draws, field)) / unit
        assert x.min() >= lo - 1e-6 and x.max() <= hi + 1e-6 and x.max() - x.min() > 0.8 * (hi - lo), field
    # Delays: every whole number of control steps in range, about equally often.
    obs_delay = np.asarray(draws.obs_delay)
    assert set(np.unique(obs_delay)) == {0, 1, 2, 3, 4} and np.bincount(obs_delay).min() > 50
    assert set(np.unique(np.asarray(draws.action_delay))) == {0, 1, 2}
    # The numpy twin of the same uniforms: the same draws (float64 from float32 uniforms).
    one = R.draw(np.asarray(u[7], np.float64), cfg, n_bodies, n_act, np)
    ref = jax.tree_util.tree_map(lambda x: np.asarray(x)[7], draws)
    for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(ref)):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    # A fixed range (low = high) is exactly its value; the nominal draws are the nominal env.
    fixed = R.draw(np.asarray(u[0]), EnvConfig(randomize=RandomizeConfig(torque_scale_range=(1.1, 1.1))), 7, 3, np)
    assert np.all(fixed.torque_scale == np.float32(1.1)) and np.all(fixed.mass_scale == 1.0)
    assert int(fixed.obs_delay) == 0 and float(fixed.angle_noise) == 0.0


@pytest.fixture(scope="module")
def light():
    """The light model with randomisation on: env, native twin, one compiled step and reset."""
    cfg = EnvConfig(randomize=WIDE, model=LIGHT)
    env = ExoGaitEnv(cfg)
    native = NativeExoGaitEnv(cfg, model=env.model, desired=env.desired_set, baseline=env.baseline_set)
    return {"cfg": cfg, "env": env, "native": native, "step": jax.jit(env.step), "reset": jax.jit(env.reset_to)}


def _rand(env, **values):
    """A nominal numpy Randomization with some fields set."""
    r = R.nominal(env.config, *R.sizes(env.mj_model, env.config), np)
    return r.replace(**{k: np.asarray(v, np.int32 if k.endswith("delay") else np.float32) for k, v in values.items()})


HAND = dict(mass_scale=[1.1, 0.9, 1.2, 0.8, 1.15, 0.85, 1.05], damping_scale=[2.0, 0.5, 1.5, 1.0, 1.0, 3.0],
            frictionloss_scale=[0.5, 2.0, 1.0, 1.0, 0.25, 1.0], armature_scale=[1.5, 0.5, 2.0, 1.0, 1.0, 1.0],
            floor_friction_scale=0.6, torque_scale=[0.8, 1.2, 1.1], user_gain_scale=1.5, user_torque_scale=2.0)


def test_each_field_is_the_drawn_factor_on_the_model_by_hand(light):
    env, native = light["env"], light["native"]
    rand = _rand(env, **HAND)
    m = env.model.mj_model
    got = R.apply_mjx(env.mjx_model, jax.tree_util.tree_map(jnp.asarray, rand), env._rand_index)
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in
              ("pelvis", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l")]
    assert sorted(bodies) == list(range(1, 8))
    want_mass = m.body_mass.copy()
    want_inertia = m.body_inertia.copy()
    for b, s in zip(range(1, 8), HAND["mass_scale"]):
        want_mass[b] *= s
        want_inertia[b] *= s
    np.testing.assert_allclose(np.asarray(got.body_mass), want_mass, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(got.body_inertia), want_inertia, rtol=1e-6)
    hinges = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_{s}")]
              for s in ("r", "l") for j in ("hip", "knee", "ankle")]
    for field, key in (("dof_damping", "damping_scale"), ("dof_frictionloss", "frictionloss_scale"),
                       ("dof_armature", "armature_scale")):
        want = getattr(m, field).copy()
        want[hinges] *= np.asarray(HAND[key])
        np.testing.assert_allclose(np.asarray(getattr(got, field)), want, rtol=1e-6, err_msg=field)
        assert np.abs(want - getattr(m, field)).max() > 0  # the check is not trivial
    want = m.geom_friction.copy()
    for g in ("floor", "heel_r", "toe_r", "heel_l", "toe_l"):
        want[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g), 0] *= 0.6
    np.testing.assert_allclose(np.asarray(got.geom_friction), want, rtol=1e-6)
    users = np.concatenate([env.model.user_actuator["r"], env.model.user_actuator["l"]])
    for field in ("actuator_ctrlrange", "actuator_forcerange"):
        want = getattr(m, field).copy()
        want[users] *= 2.0
        np.testing.assert_allclose(np.asarray(getattr(got, field)), want, rtol=1e-6)
    # The native twin writes the same values into its own copy of the MjModel at reset.
    native.reset_to({**_native_spec(), "rand": rand})
    for field in R.MODEL_FIELDS:
        np.testing.assert_allclose(getattr(native.mj_model, field), np.asarray(getattr(got, field)), rtol=1e-6)
    np.testing.assert_array_equal(env.model.mj_model.body_mass, want_mass / np.r_[1.0, HAND["mass_scale"]])


def _spec(env, rand, index=0):
    spec = env.sample_spec(jax.random.PRNGKey(index))
    return spec.replace(rand=jax.tree_util.tree_map(jnp.asarray, rand))


def test_a_randomised_step_is_native_mujoco_on_the_hand_edited_model(light):
    """MJX with the draws in the spec = native mj_step on an MjModel edited by hand (not through
    randomize.model_fields); the exo's applied torque is the command times its drawn scale; the
    user's gains and limit are scaled."""
    env, step = light["env"], light["step"]
    rand = _rand(env, **HAND)
    spec = _spec(env, rand, 3)
    s0 = light["reset"](spec, jax.random.PRNGKey(4))
    action = jnp.array([0.4, -0.7, 0.2])
    s1 = step(s0, action)
    exo = np.asarray(s1.pipeline_state.actuator_force[env._exo_act])
    np.testing.assert_allclose(exo, 220.0 * np.asarray(action) * np.asarray(HAND["torque_scale"]), rtol=1e-5)
    m = copy.deepcopy(env.mj_model)
    m.body_mass[1:] *= HAND["mass_scale"]
    m.body_inertia[1:] *= np.asarray(HAND["mass_scale"])[:, None]
    for field, key in (("dof_damping", "damping_scale"), ("dof_frictionloss", "frictionloss_scale"),
                       ("dof_armature", "armature_scale")):
        getattr(m, field)[env.model.qvel_joint["r"]] *= HAND[key][:3]
        getattr(m, field)[env.model.qvel_joint["l"]] *= HAND[key][3:]
    users = np.concatenate([env.model.user_actuator["r"], env.model.user_actuator["l"]])
    m.actuator_ctrlrange[users] *= 2.0
    m.actuator_forcerange[users] *= 2.0
    d = mujoco.MjData(m)
    d0 = s0.pipeline_state
    d.qpos[:], d.qvel[:] = np.asarray(d0.qpos), np.asarray(d0.qvel)
    tgt_b, tgt_h, vtgt_b, vtgt_h = (np.asarray(x, np.float64) for x in env._user_targets(spec, 0.0))
    kp, kd = 1.5 * float(spec.kp), 1.5 * float(spec.kd)
    lim = 2.0 * float(spec.user_torque_limit)
    for _ in range(env.n_substeps):  # the user's PD every update_dt (= physics_dt here)
        qa, va = d.qpos[env._q_aff], d.qvel[env._v_aff]
        qo, vo = d.qpos[env._q_oth], d.qvel[env._v_oth]
        d.ctrl[:] = 0.0
        d.ctrl[np.asarray(env._exo_act)] = 220.0 * np.asarray(action) * np.asarray(HAND["torque_scale"])
        d.ctrl[np.asarray(env._user_aff)] = np.clip(kp * (tgt_b - qa) + kd * (vtgt_b - va), -lim, lim)
        d.ctrl[np.asarray(env._user_oth)] = np.clip(kp * (tgt_h - qo) + kd * (vtgt_h - vo), -lim, lim)
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.qvel), d.qvel, atol=2e-3, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.qpos), d.qpos, atol=2e-5)
    # ... and it is not the nominal step: the draws move the result.
    nominal = step(light["reset"](_spec(env, _rand(env), 3), jax.random.PRNGKey(4)), action)
    assert np.abs(np.asarray(nominal.pipeline_state.qvel) - d.qvel).max() > 20 * 2e-3


def test_delay_lines_delay_by_exactly_k_control_steps(light):
    """Observation latency k: the observation at step t is the fresh one of step t - k (the reset's
    before that); control delay j: the exo applies the command of step t - j (none before)."""
    env, step = light["env"], light["step"]
    k, j = 3, 2
    s = light["reset"](_spec(env, _rand(env, obs_delay=k, action_delay=j), 5), jax.random.PRNGKey(6))
    fresh, seen, applied = [np.asarray(s.info["obs_line"][0])], [np.asarray(s.obs)], []
    actions = [np.array([0.1, -0.2, 0.3]) * (t + 1) / 6 for t in range(6)]
    for a in actions:
        s = step(s, jnp.asarray(a))
        fresh.append(np.asarray(s.info["obs_line"][0]))
        seen.append(np.asarray(s.obs))
        applied.append(np.asarray(s.pipeline_state.actuator_force[env._exo_act]) / 220.0)
    for t in range(len(seen)):
        np.testing.assert_array_equal(seen[t], fresh[max(t - k, 0)], err_msg=f"step {t}")
    assert np.abs(fresh[1] - fresh[0]).max() > 1e-3  # the readings do change from step to step
    for t in range(len(actions)):
        want = actions[t - j] if t >= j else np.zeros(3)
        np.testing.assert_allclose(applied[t], want, rtol=1e-5, atol=1e-7, err_msg=f"step {t}")


def test_native_delay_lines_delay_by_exactly_k_control_steps(light):
    """The native twin's delay lines, by hand as for MJX (no compile)."""
    env, native = light["env"], light["native"]
    k, j = 2, 1
    spec = {**_native_spec(), "rand": _rand(env, obs_delay=k, action_delay=j, torque_scale=[1.0, 1.0, 1.0])}
    seen = [native.reset_to(spec)]
    fresh = [native._obs_line[0].copy()]
    actions = [np.array([0.1, -0.2, 0.3]) * (t + 1) / 5 for t in range(5)]
    applied = []
    for a in actions:
        obs, *_ = native.step(a)
        seen.append(obs)
        fresh.append(native._obs_line[0].copy())
        applied.append(native.data.actuator_force[np.asarray(env._exo_act)] / 220.0)
    for t in range(len(seen)):
        np.testing.assert_array_equal(seen[t], fresh[max(t - k, 0)], err_msg=f"step {t}")
    for t in range(len(actions)):
        np.testing.assert_allclose(applied[t], actions[t - j] if t >= j else np.zeros(3), atol=1e-12)


def test_sensor_noise_has_the_drawn_sd_and_errors_follow_the_noisy_angle(light):
    env, step = light["env"], light["step"]
    layout, sides = env.observation_layout, env.config.actuated_sides
    idx = {f: feature_indices(layout, sides, f) for f in ("angle", "velocity", "exo_velocity", "error", "goal")}
    s = light["reset"](_spec(env, _rand(env, angle_noise=np.deg2rad(1.0), velocity_noise=np.deg2rad(10.0)), 7),
                       jax.random.PRNGKey(8))
    dq, dv = [], []
    for _ in range(60):
        s = step(s, jnp.zeros(3))
        obs = np.asarray(s.obs)
        q, v, goal = (np.asarray(x) for x in env.tracked_truth(s))
        dq.append(obs[idx["angle"]] - q)
        dv.append(obs[idx["velocity"]] - v)
        np.testing.assert_array_equal(obs[idx["velocity"]], obs[idx["exo_velocity"]])  # one encoder
        np.testing.assert_allclose(obs[idx["error"]], goal - obs[idx["angle"]], atol=1e-6)
        np.testing.assert_allclose(obs[idx["goal"]], goal, atol=1e-7)  # goals stay exact
    sd_q, sd_v = np.rad2deg(np.std(dq)), np.rad2deg(np.std(dv))
    assert 0.8 < sd_q < 1.2 and 8.0 < sd_v < 12.0, (sd_q, sd_v)
    assert abs(np.rad2deg(np.mean(dq))) < 0.25


def test_spasticity_and_perturbations_act_on_the_user_torque(light):
    """[env.user]'s options through the spec: pulses of the set peak start and end; spasticity
    resists fast joints by gain x excess speed."""
    env, step = light["env"], light["step"]
    s = light["reset"](_spec(env, _rand(env, perturbation_torque=30.0), 9), jax.random.PRNGKey(10))
    pulses = []
    for _ in range(120):
        s = step(s, jnp.zeros(3))
        pulses.append(np.asarray(s.info["perturb_torque"]))
    pulses = np.abs(np.asarray(pulses))
    assert pulses.max() > 3.0 and pulses.max() <= 30.0 and (pulses == 0).mean() > 0.5
    v = jnp.array([0.5, -3.0, 4.0])
    gain = jnp.asarray(8.0)
    np.testing.assert_allclose(np.asarray(env._spasticity(v, gain)), [0.0, 8.0 * 2.0, -8.0 * 3.0], rtol=1e-6)


OLD_INFO = {"rng", "spec", "step", "episode_length", "stride_time", "truncation", "qacc", "perturb_torque",
            "perturb_left"}


def test_off_leaves_the_env_as_it_was(light):
    """Off (the default): no draws in the spec, no delay lines, the training draws as before."""
    env = light["env"]
    plain = ExoGaitEnv(dataclasses.replace(env.config, randomize=RandomizeConfig()), model=env.model)
    key = jax.random.PRNGKey(11)
    spec, drawn = plain.sample_spec(key), env.sample_spec(key)
    assert spec.rand is None and drawn.rand is not None
    for name in ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit"):
        assert np.asarray(getattr(spec, name)) == np.asarray(getattr(drawn, name)), name  # own key stream
    assert set(plain.reset_to(spec, jax.random.PRNGKey(12)).info) == OLD_INFO
    with pytest.raises(ValueError, match="env.randomize is off"):
        plain.reset_to(_spec(env, _rand(env), 11), jax.random.PRNGKey(12))
    with pytest.raises(ValueError, match="env.randomize is off"):
        NativeExoGaitEnv(plain.config, model=env.model).reset_to({"rand": _rand(env), **_native_spec()})


def _native_spec() -> dict:
    return {"desired_index": 0, "baseline_index": 0, "desired_scale": 1.0, "baseline_scale": 1.0, "kp": 200.0,
            "kd": 10.0, "user_torque_limit": 60.0}


@pytest.mark.slow
def test_nominal_draws_match_the_env_without_randomisation(light):
    """With every factor nominal the randomised program tracks the plain env step for step."""
    env, step = light["env"], light["step"]
    plain = ExoGaitEnv(dataclasses.replace(env.config, randomize=RandomizeConfig()), model=env.model)
    spec = env.sample_spec(jax.random.PRNGKey(11)).replace(rand=None)
    a = light["reset"](spec, jax.random.PRNGKey(12))  # rand None: filled with the nominal draws
    b = plain.reset_to(spec, jax.random.PRNGKey(12))
    assert set(a.info) == OLD_INFO | {"obs_line", "action_line"}
    plain_step = jax.jit(plain.step)
    for t in range(8):
        action = jnp.array([0.3, -0.2, 0.1]) * np.cos(t)
        a, b = step(a, action), plain_step(b, action)
        np.testing.assert_allclose(np.asarray(a.obs), np.asarray(b.obs), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(float(a.reward), float(b.reward), rtol=1e-5)


@pytest.mark.slow
def test_native_twin_reproduces_a_randomised_mjx_episode(tmp_path):
    """The full model with every factor drawn: the native twin draws what MJX drew for the same key,
    gets the same sensor noise from the episode key, and tracks MJX within the sim-to-sim tolerance
    of the smooth test policy on the episodes of tests/test_eval_rollout.py (Stage 1 patterns,
    scales 0.5 and 1.2, protocol seed 7)."""
    from eval_helpers import SMALL_SCALES, write_pd_policy
    from exojax import policy as np_policy
    from exojax.eval import controllers as C
    from exojax.eval import protocol as P
    from exojax.eval.rollout import episode_keys, run_specs, specs_of
    from exojax.sim.native import reset_noise

    cfg = EnvConfig(randomize=dataclasses.replace(WIDE, angle_noise_deg_range=(0.0, 0.3),
                                                  velocity_noise_deg_s_range=(0.0, 3.0)))
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    env = ExoGaitEnv(cfg, desired=pats, baseline=baseline)
    native = NativeExoGaitEnv(cfg, model=env.model, desired=pats, baseline=baseline)
    policy_dir = write_pd_policy(tmp_path / "policy", env.observation_layout)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=7, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=SMALL_SCALES, repetitions=1)
    n = 4
    spec_keys = jax.random.split(jax.random.PRNGKey(21), n)
    rand = jax.tree_util.tree_map(np.asarray, jax.vmap(env.sample_spec)(spec_keys).rand)
    for i in range(n):  # the native twin's own draw from the spec key is MJX's
        mine = native.draw_randomization(spec_keys[i])
        for a, b in zip(jax.tree_util.tree_leaves(mine), jax.tree_util.tree_leaves(rand)):
            np.testing.assert_allclose(a, np.asarray(b)[i], rtol=1e-6)
    assert len(set(np.asarray(rand.obs_delay))) > 1
    keep = np.array([0, 3, 6, 9])
    # Tracking without delays: with 20-60 ms in the loop this stiff PD oscillates, and an oscillating
    # loop amplifies any float32 / float64 difference (the delay lines of both twins are checked by
    # hand in the tests above); everything else as drawn.
    rand = rand.replace(obs_delay=np.zeros_like(rand.obs_delay), action_delay=np.zeros_like(rand.action_delay))
    specs = jax.tree_util.tree_map(lambda x: np.asarray(x)[keep], specs_of(prot)).replace(rand=rand)
    # The start states of those episodes there: reset keys fold_in(PRNGKey(7), keep).
    mjx_res = run_specs(env, C.policy(env, policy_dir), specs, seed=7, batch_size=n, key_index=keep)
    pol = np_policy.load(policy_dir)
    keys = episode_keys(7, int(keep.max()) + 1)[keep]
    joints = ("hip", "knee", "ankle")
    for i in range(n):
        spec = jax.tree_util.tree_map(lambda x, i=i: x[i], specs)
        obs = native.reset_to(spec, *reset_noise(keys[i], cfg), key=keys[i])
        ang = [np.rad2deg(native.tracked_truth()[0])]
        err = []
        for _ in range(native.episode_length()):
            obs, _, done, m = native.step(pol(obs))
            ang.append(np.rad2deg(native.tracked_truth()[0]))
            err.append([m[f"abs_err_{j}_deg"] for j in joints])
            if done:
                break
        ang = np.asarray(ang)
        diff = np.abs(ang - mjx_res.angle_deg[i, : len(ang)]).max()
        mae_diff = np.abs(np.mean(err, 0) - [mjx_res.metrics[f"mae_{j}_deg"][i] for j in joints]).max()
        print(f"episode {i}: max angle difference {diff:.3f} deg, MAE difference {mae_diff:.4f} deg")
        assert diff < 0.5 and mae_diff < 0.05
