"""The protocol in native MuJoCo (`exojax.sim.native`): the same episodes, numpy controllers.

Episode i starts from the reset noise the MJX rollout draws for it (`fold_in(PRNGKey(seed),
i)`, see `exojax.eval.rollout`), so MJX and native runs of one protocol differ only by the
engine. Controllers mirror `exojax.eval.controllers` in numpy: `zero`, `pd` (same gains),
`computed-torque` (same law, probes through `mj_forward` on a scratch MjData), `policy` (the
exported actor through the numpy loader `exojax.policy.load`, what users deploy).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from exojax.config import ConfigError
from exojax.eval import controllers as C
from exojax.eval.protocol import Protocol
from exojax.eval.rollout import RolloutResult, _summarise, episode_keys, joint_ranges, safety_update, safety_zeros
from exojax.sim.native import NativeExoGaitEnv, reset_noise
from exojax.sim.observation import JOINTS, feature_indices

NativeController = Callable[[np.ndarray, NativeExoGaitEnv], np.ndarray]


def _obs_index(env: NativeExoGaitEnv, feature: str) -> np.ndarray:
    return np.asarray(feature_indices(env.observation_layout, env.config.actuated_sides, feature))


def zero(env: NativeExoGaitEnv) -> NativeController:
    """No exo command (the user alone, or the impedance driver alone on its desired trajectory)."""
    return lambda obs, _env: np.zeros(env.action_size)


def pd(env: NativeExoGaitEnv, kp=C.PD_KP, kd=C.PD_KD) -> NativeController:
    """numpy twin of `controllers.pd`."""
    i_err, i_vel = _obs_index(env, "error"), _obs_index(env, "velocity")
    n = len(env.config.actuated_sides)
    kp_a, kd_a = np.tile(np.asarray(kp, np.float64), n), np.tile(np.asarray(kd, np.float64), n)
    limit = env.config.torque_limit
    return lambda obs, _env: np.clip((kp_a * obs[i_err] - kd_a * obs[i_vel]) / limit, -1.0, 1.0)


def computed_torque(env: NativeExoGaitEnv, wn=C.CT_WN, zeta=C.CT_ZETA, *, lookahead: float = C.CT_LOOKAHEAD,
                    probe_nm: float = 10.0) -> NativeController:
    """numpy twin of `controllers.computed_torque` (see there for the law)."""
    sides = env.config.actuated_sides
    q_idx = np.concatenate([env.model.qpos_joint[s] for s in sides])
    v_idx = np.concatenate([env.model.qvel_joint[s] for s in sides])
    n = len(v_idx)
    wn_a = np.tile(np.asarray(wn, np.float64), len(sides))
    kp, kd = wn_a**2, 2.0 * np.tile(np.asarray(zeta, np.float64), len(sides)) * wn_a
    scratch = mujoco.MjData(env.mj_model)
    limit = env.config.torque_limit
    observed = env.config.randomize.enabled
    i_ang, i_vel = _obs_index(env, "angle"), _obs_index(env, "velocity")
    nominal = env.nominal_mj_model  # MJX's controller keeps the nominal model too

    def ctrl(obs, e):
        s = e.spec
        phase = (e.step_count + lookahead) * e.control_dt / e.desired.stride_time[s["desired_index"]]
        phases = [phase] + ([phase + 0.5] if len(sides) == 2 else [])
        q_des = np.concatenate([e.desired.lookup(s["desired_index"], p)[0] for p in phases]) * s["desired_scale"]
        qd_des = np.concatenate([e.desired.lookup(s["desired_index"], p)[1] for p in phases]) * s["desired_scale"]
        qdd_des = np.concatenate([e.desired.acceleration(s["desired_index"], p) for p in phases]) * s["desired_scale"]
        d = e.data
        q, qd = (obs[i_ang], obs[i_vel]) if observed else (d.qpos[q_idx], d.qvel[v_idx])
        a_ref = qdd_des + kp * (q_des - q) + kd * (qd_des - qd)
        acc = np.zeros((n + 1, n))
        for p in range(n + 1):
            mujoco.mj_copyData(scratch, nominal, d)
            scratch.ctrl[:] = 0.0
            if observed:
                scratch.qpos[q_idx], scratch.qvel[v_idx] = q, qd
            if p > 0:
                scratch.qfrc_applied[v_idx[p - 1]] += probe_nm
            mujoco.mj_forward(nominal, scratch)
            acc[p] = scratch.qacc[v_idx]
        a_mat = ((acc[1:] - acc[0]) / probe_nm).T
        with np.errstate(all="ignore"):
            tau = np.linalg.solve(a_mat, a_ref - acc[0])
        action = np.clip(tau / limit, -1.0, 1.0)
        return np.where(np.isfinite(action), action, 0.0)

    return ctrl


def make(name: str, env: NativeExoGaitEnv, *, policy_dir: str | Path | None = None) -> NativeController:
    """Native controller `name` (one of controllers.NAMES), for an env built from `controllers.env_config_for`."""
    if env.config.drive == "impedance" and name in ("pd", "computed-torque", "oracle"):
        if name != "pd" or env.config.driver.feedback != "pd":
            raise ConfigError(f"controller {name!r}: the native twin runs the impedance driver's PD law only "
                              "(computed torque and the oracle at physics rate are MJX-only; use --engine mjx)")
        return zero(env)
    if name == "oracle":
        raise ConfigError("controller 'oracle' runs on the impedance drive only")
    if name == "mpc":
        raise ConfigError("controller 'mpc' plans on the MJX env's own step: use --engine mjx")
    baselines = {"zero": zero, "pd": pd, "computed-torque": computed_torque}
    if name in baselines:
        return baselines[name](env)
    if name == "policy":
        if policy_dir is None:
            raise ConfigError("controller 'policy' needs a policy folder (DIR/policy)")
        from exojax import policy as np_policy

        pol = np_policy.load(policy_dir)
        if pol.obs_size != env.observation_size:
            raise ConfigError(f"{policy_dir}: policy expects {pol.obs_size} observations, the env has "
                              f"{env.observation_size}")
        return lambda obs, _env: pol(obs)
    raise ConfigError(f"controller {name!r}: must be one of {', '.join(C.NAMES)}")


def run_protocol_native(env: NativeExoGaitEnv, protocol: Protocol, controller: NativeController, *,
                        seed: int, key_offset: int = 0,
                        progress: Callable[[int, int], None] | None = None) -> RolloutResult:
    """All episodes of `protocol` in native MuJoCo, one after another (deterministic).

    Episode i starts from the MJX rollout's reset noise of episode `key_offset + i`.
    `progress(done, n)` is called after every tenth of the episodes.
    """
    if list(env.desired_set.names) != list(protocol.patterns.names):
        raise ValueError("the native env's desired set is not the protocol's pattern set")
    n = len(protocol)
    keys = episode_keys(seed, key_offset + n)[key_offset:]
    i_ang, i_goal = _obs_index(env, "angle"), _obs_index(env, "goal")
    joints = tuple(env.tracked_names)
    nj = len(joints)
    t_max = int(env.episode_lengths[np.asarray(protocol.desired_index)].max())
    ang = np.full((n, t_max + 1, nj), np.nan)
    goal = np.full((n, t_max + 1, nj), np.nan)
    exo_tr = np.full((n, t_max, nj), np.nan)
    acc = {k: np.zeros((n,) + shape) for k, shape in (
        ("steps", ()), ("return", ()), ("failure", ()), ("abs_err", (nj,)), ("abs_exo", (nj,)), ("abs_user", (3,)),
        ("exo_work", (nj,)), ("exo_abs_work", (nj,)), ("user_work", (3,)), ("user_abs_work", (3,)))}
    safety = {k: np.zeros((n, nj)) for k in safety_zeros(nj, np)}
    ranges = joint_ranges(env)
    sides = env.config.actuated_sides
    q_idx = np.concatenate([env.model.qpos_joint[s] for s in sides])
    v_idx = np.concatenate([env.model.qvel_joint[s] for s in sides])
    fields = ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit")

    def truth(obs):
        """Angle and goal (rad): the observation's, or the true ones where `env.randomize` may disturb it."""
        if env.config.randomize.enabled:
            q, _, g = env.tracked_truth()
            return q, g
        return obs[i_ang], obs[i_goal]

    for i in range(n):
        spec = {f: getattr(protocol, f)[i] for f in fields}
        nq, nv = reset_noise(keys[i], env.config)
        obs = env.reset_to(spec, nq, nv, key=keys[i])
        q0, g0 = truth(obs)
        ang[i, 0], goal[i, 0] = np.rad2deg(q0), np.rad2deg(g0)
        prev_exo, has_prev = np.zeros(nj), 0.0
        for t in range(env.episode_length()):
            action = controller(obs, env)
            obs1, reward, done, m = env.step(action)
            err = np.asarray([m[f"abs_err_{j}_deg"] for j in joints])
            exo = np.asarray([m[f"exo_torque_{j}"] for j in joints])
            user = np.asarray([m[f"user_torque_{j}"] for j in JOINTS])
            q1, g1 = truth(obs1)
            dq = 0.0 if m["failure"] else q1 - q0
            acc["steps"][i] += 1
            acc["return"][i] += reward
            acc["failure"][i] = max(acc["failure"][i], m["failure"])
            acc["abs_err"][i] += err
            acc["abs_exo"][i] += np.abs(exo)
            acc["abs_user"][i] += np.abs(user)
            acc["exo_work"][i] += exo * dq
            acc["exo_abs_work"][i] += np.abs(exo * dq)
            acc["user_work"][i] += user * (dq[:3] if np.ndim(dq) else dq)
            acc["user_abs_work"][i] += np.abs(user * (dq[:3] if np.ndim(dq) else dq))
            counted = 0.0 if m["failure"] else 1.0
            step_safety = safety_update({k: v[i] for k, v in safety.items()}, exo, prev_exo, has_prev,
                                        env.data.qvel[v_idx], env.data.qpos[q_idx], ranges, env.config.torque_limit,
                                        env.control_dt, counted, np)
            for k, v in step_safety.items():
                safety[k][i] = v
            prev_exo, has_prev = exo, 1.0
            ang[i, t + 1], goal[i, t + 1], exo_tr[i, t] = np.rad2deg(q1), np.rad2deg(g1), exo
            obs, q0 = obs1, q1
            if done:
                break
        if progress is not None and ((i + 1) % max(1, n // 10) == 0 or i + 1 == n):
            progress(i + 1, n)
    return RolloutResult(metrics=_summarise({**acc, **safety}, joints), angle_deg=ang, goal_deg=goal, exo_torque=exo_tr,
                         joint_names=joints)
