"""The simulated user's options against a hand computation: perturbation pulses, spasticity, the
healthy leg's scaled target (`user.healthy_leg_scaled`) and the other leg's observation (`obs.other_leg`).

One compiled single-env step of the light model (fixed pelvis, no contacts, no muscles) with
every option on. The hand computation replays one control step in native MuJoCo from the
MJX state before it (the user's torque held for the step): the user's PD toward the scaled
baseline (affected leg) and toward the desired pattern half a cycle later (healthy leg), plus
the step's pulse and the spasticity torque -gain * sign(v) * max(|v| - threshold, 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from exojax import gait
from exojax.sim.env import EpisodeSpec, ExoGaitEnv
from exojax.sim.env_config import EnvConfig, ObsConfig, UserConfig
from exojax.sim.model import ModelConfig

LIGHT = ModelConfig(pelvis="fixed", contacts=False, muscles=False)
# update_dt = control_dt: the user's torque is computed once per control step, from the state the
# MJX step starts from, so the hand computation sees exactly the same state (no float32 / float64 drift).
USER = UserConfig(healthy_leg_scaled=True, perturbation_torque=30.0, perturbation_rate=20.0,
                  perturbation_duration=0.03, spasticity_gain=6.0, spasticity_threshold=0.3, update_dt=0.01)
SCALE = 0.6  # desired scale: the healthy leg's scaled and plain targets differ by 40 %


@pytest.fixture(scope="module")
def light():
    env = ExoGaitEnv(EnvConfig(model=LIGHT, user=USER, obs=ObsConfig(other_leg=True)))
    return {"env": env, "step": jax.jit(env.step), "reset": jax.jit(env.reset_to)}


def _spec(env: ExoGaitEnv) -> EpisodeSpec:
    f = lambda v, dt=jnp.float32: jnp.asarray(v, dt)  # noqa: E731
    return EpisodeSpec(desired_index=f(2, jnp.int32), desired_scale=f(SCALE), baseline_index=f(1, jnp.int32),
                       baseline_scale=f(0.8), kp=f(180.0), kd=f(9.0), user_torque_limit=f(60.0))


def _rollout(light, n: int, action=(0.6, -0.8, 0.5)):
    env = light["env"]
    states = [light["reset"](_spec(env), jax.random.PRNGKey(3))]
    for _ in range(n):
        states.append(light["step"](states[-1], jnp.asarray(action)))
    return states


def _user_torque_by_hand(env: ExoGaitEnv, s0, pulse: np.ndarray, d: mujoco.MjData):
    """(affected, healthy) user torque from the state `d` during the control step after `s0`."""
    m, u, spec = env.model, env.config.user, s0.info["spec"]
    phase = float(s0.info["step"]) * env.control_dt / float(s0.info["stride_time"])
    stride = float(env.desired.stride_time[int(spec.desired_index)])
    b = int(spec.baseline_index)
    qb, vb = (np.asarray(x, np.float64) for x in gait.lookup(env.baseline, b, phase))
    vb = vb * float(env.baseline.stride_time[b]) / stride  # the baseline replayed at the desired cadence
    qh, vh = (np.asarray(x, np.float64) for x in gait.lookup(env.desired, int(spec.desired_index), phase + 0.5))
    s, sb = float(spec.desired_scale), float(spec.baseline_scale)
    kp, kd, lim = float(spec.kp), float(spec.kd), float(spec.user_torque_limit)
    qa, va = d.qpos[m.qpos_joint["r"]], d.qvel[m.qvel_joint["r"]]
    qo, vo = d.qpos[m.qpos_joint["l"]], d.qvel[m.qvel_joint["l"]]
    spastic = -u.spasticity_gain * np.sign(va) * np.maximum(np.abs(va) - u.spasticity_threshold, 0.0)
    aff = np.clip(kp * (sb * qb - qa) + kd * (sb * vb - va), -lim, lim) + pulse + spastic
    healthy = np.clip(kp * (s * qh - qo) + kd * (s * vh - vo), -lim, lim)
    return aff, healthy, spastic


def test_a_control_step_is_the_hand_computed_user_in_native_mujoco(light):
    env = light["env"]
    m = env.model
    states = _rollout(light, 12)
    checked_pulse = checked_spastic = 0
    for s0, s1 in zip(states[:-1], states[1:]):
        pulse = np.asarray(s1.info["perturb_torque"], np.float64)  # the pulse this step applied
        d = mujoco.MjData(env.mj_model)
        d.qpos[:], d.qvel[:] = np.asarray(s0.pipeline_state.qpos), np.asarray(s0.pipeline_state.qvel)
        d.ctrl[:] = np.asarray(s0.pipeline_state.ctrl)
        d.ctrl[env._exo_act] = np.asarray([0.6, -0.8, 0.5]) * 220.0 / env.config.model.exo_gear
        every = env.config.user_substeps
        for i in range(env.n_substeps):
            if i % every == 0:
                aff, healthy, spastic = _user_torque_by_hand(env, s0, pulse, d)
                d.ctrl[m.user_actuator["r"]] = aff
                d.ctrl[m.user_actuator["l"]] = healthy
                checked_spastic += int(np.abs(spastic).max() > 0.5)
            mujoco.mj_step(env.mj_model, d)
        ctrl = np.asarray(s1.pipeline_state.ctrl)
        np.testing.assert_allclose(ctrl[m.user_actuator["r"]], d.ctrl[m.user_actuator["r"]], atol=2e-3)
        np.testing.assert_allclose(ctrl[m.user_actuator["l"]], d.ctrl[m.user_actuator["l"]], atol=2e-3)
        np.testing.assert_allclose(np.asarray(s1.pipeline_state.qpos), d.qpos, atol=2e-4)
        checked_pulse += int(np.abs(pulse).max() > 1.0)
    assert checked_pulse >= 3 and checked_spastic >= 3  # both terms were exercised, not zero


def test_perturbation_pulses_have_the_configured_length_and_peak(light):
    """Each pulse holds one size, |size| <= peak, for round(duration / control_dt) steps; none
    starts while another runs on the same joint."""
    env, u = light["env"], light["env"].config.user
    n = round(u.perturbation_duration / env.control_dt)
    states = _rollout(light, 60, action=(0.0, 0.0, 0.0))
    torque = np.stack([np.asarray(s.info["perturb_torque"]) for s in states[1:]])
    left = np.stack([np.asarray(s.info["perturb_left"]) for s in states[1:]])
    assert np.abs(torque).max() <= u.perturbation_torque and np.abs(torque).max() > 3.0
    pulses = 0
    for j in range(3):
        on = left[:, j] > 0
        assert np.array_equal(on, torque[:, j] != 0.0)
        starts = [k for k in range(len(left)) if on[k] and (k == 0 or not on[k - 1])]
        for k in starts:
            assert left[k, j] == n
            if k + n < len(left):
                pulses += 1
                np.testing.assert_array_equal(left[k:k + n, j], np.arange(n, 0, -1))
                assert (torque[k:k + n, j] == torque[k, j]).all() and left[k + n, j] == 0
    assert pulses >= 3


def test_other_leg_observation_is_the_unactuated_legs_state(light):
    env = light["env"]
    m = env.model
    names = [e["name"] for e in env.observation_layout]
    tail = [f"{j}_l.{f}" for j in ("hip", "knee", "ankle") for f in ("angle", "velocity")]
    assert names[-6:] == tail
    for s in _rollout(light, 3):
        d = s.pipeline_state
        want = np.stack([np.asarray(d.qpos)[m.qpos_joint["l"]], np.asarray(d.qvel)[m.qvel_joint["l"]]], -1)
        np.testing.assert_array_equal(np.asarray(s.obs)[-6:], want.reshape(-1).astype(np.float32))
