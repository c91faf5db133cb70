"""Controllers evaluated on the protocol: zero, joint PD, computed torque, a trained policy.

A controller is pure: `action = controller(obs, state)` (action in [-1, 1] per actuated exo
joint, times the env's torque limit = N m), jit / vmap-able. It is a `Controller` = a
function of (params, obs, state) plus its params pytree, so the rollout can vmap over
per-episode params (the PD gain search runs every grid point in one program).

- `zero`: no exo torque (the user alone, against the passive muscles).
- `pd`: joint-space PD on what the policy also sees, the observation's error and joint
  velocity: tau = kp * error - kd * velocity (the D term damps the joint velocity, not
  the error rate; the observation carries no desired velocity). Gains per joint come
  from a grid search on the training (desired) patterns, `exojax.eval.tune`.
- `computed-torque`: model-based with the simulator's own model (the upper bound for a
  controller with a perfect model of the exo and body, see `computed_torque`).
- `policy`: the exported actor (DIR/policy) rebuilt as a jnp MLP, the same forward as
  the numpy loader `exojax.policy` (an ensemble folder: the mean of its members' actions).
- `mpc`: sampling model-predictive control on the simulator itself (`exojax.eval.mpc`), around
  the driver (zero action) or around a run's policy: an evaluation-only floor, MJX only.

On the impedance drive (`env.drive = "impedance"`) the baselines run inside the physics loop
as the driver's feedback law, with zero action (`env_config_for`): `pd` is the driver itself,
`computed-torque` and `oracle` (computed torque that also knows the user's torque) replace
its PD. `oracle` exists only there: it always runs on the impedance drive. `zero` always runs
on the torque drive with no torque: the user alone, whatever the drive.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from exojax import policy as np_policy
from exojax.config import ConfigError
from exojax.eval import mpc as mpc_planner
from exojax.eval.desired import desired_state
from exojax.sim import driver, env_config
from exojax.sim.observation import feature_indices

NAMES = ("zero", "pd", "computed-torque", "oracle", "policy", "mpc")
# The controllers that read a run's exported policy (RUN/policy/): the policy itself, and MPC around it.
WITH_POLICY = ("policy", "mpc")

# PD gains per joint (hip, knee, ankle), from the grid search in `exojax.eval.tune`.
PD_KP, PD_KD = env_config.PD_KP, env_config.PD_KD
# Computed-torque feedback per joint: qacc_ref = qdd_des + kp e + kd e_dot with kp = wn^2
# (1/s^2) and kd = 2 zeta wn (1/s), from the same search on the training patterns.
CT_WN = (140.0, 140.0, 140.0)
CT_ZETA = (0.7, 0.5, 0.35)
CT_LOOKAHEAD = 0.5  # control steps: the desired state at the middle of the held-torque step


@dataclass(frozen=True)
class Controller:
    """A pure controller: `fn(params, obs, state) -> action`, with its params."""

    name: str
    fn: Callable[[Any, jax.Array, Any], jax.Array]
    params: Any

    def __call__(self, obs: jax.Array, state: Any) -> jax.Array:
        """Action in [-1, 1] for one env (vmap for many)."""
        return self.fn(self.params, obs, state)


def _obs_index(env, feature: str) -> jnp.ndarray:
    """Observation indices of `feature` (e.g. "error") of every actuated joint, in action order."""
    return jnp.asarray(feature_indices(env.observation_layout, env.config.actuated_sides, feature))


def _per_action(env, values) -> jnp.ndarray:
    """(hip, knee, ankle) values -> one per actuated exo joint (tiled over sides)."""
    return jnp.tile(jnp.asarray(values, jnp.float32), len(env.config.actuated_sides))


def zero(env) -> Controller:
    """No exo torque."""
    n = env.action_size
    return Controller("zero", lambda params, obs, state: jnp.zeros((n,), obs.dtype), {})


def pd(env, kp=PD_KP, kd=PD_KD) -> Controller:
    """Joint PD on the observation: tau = kp * error - kd * velocity, clipped to the limit."""
    i_err, i_vel = _obs_index(env, "error"), _obs_index(env, "velocity")
    limit = float(env.config.torque_limit)

    def fn(params, obs, state):
        tau = params["kp"] * obs[i_err] - params["kd"] * obs[i_vel]
        return jnp.clip(tau / limit, -1.0, 1.0)

    return Controller("pd", fn, {"kp": _per_action(env, kp), "kd": _per_action(env, kd)})


def computed_torque(env, wn=CT_WN, zeta=CT_ZETA, *, lookahead: float = CT_LOOKAHEAD,
                    probe_nm: float = 10.0) -> Controller:
    """Computed torque: the exo torque that gives the desired joint accelerations, on the simulator's own model.

    Reference: qacc_ref = qdd_des + kp (q_des - q) + kd (qd_des - qd) on the tracked joints
    (kp = wn^2, kd = 2 zeta wn per joint; desired acceleration from the spline,
    `exojax.eval.desired`). The torque is found through the model's forward dynamics at the
    current state: with the exo torque tau applied, the constrained forward dynamics
    (`mjx.forward`: mass matrix, gravity / Coriolis, joint damping, the passive muscle
    forces of the unexcited muscles, joint-limit, friction and foot-contact constraint
    forces) gives qacc(tau) = qacc_0 + A tau on the tracked dofs, exact up to contact and
    limit switching; A (n x n) comes from one probe of `probe_nm` per tracked dof, so
    tau = A^-1 (qacc_ref - qacc_0). This solves the same equation as inverse dynamics
    tau = M qacc + bias - passive - constraint - muscle, but lets the untracked dofs
    (pelvis, healthy leg) and the contact forces respond to tau as the simulator will.
    (Plain `mjx.inverse` with the untracked dofs at their last accelerations was unstable
    here: stiff soft contacts turn any acceleration that is inconsistent with the stance
    foot into a huge predicted contact force, so the torques chattered at the limit.)
    The user's own torque (PD toward their baseline, strength unknown) is left out of the
    model (user commands 0 in the prediction): a disturbance that only the feedback term
    fights. With a perfect model this is the upper bound of a model-based tracking
    controller whose only unknown is the user. `lookahead`: desired state taken this many
    control steps ahead (0 = now). Under `env.randomize` the tracked joints' angles and
    velocities are the observation's (delayed and noisy as the env makes them), and the model
    stays the nominal one: the randomised plant is the model's error.
    """
    m = env.mjx_model
    observed = env.config.randomize.enabled
    i_ang, i_vel = _obs_index(env, "angle"), _obs_index(env, "velocity")
    limit = float(env.config.torque_limit)
    sides = env.config.actuated_sides
    q_idx = jnp.asarray(np.concatenate([env.model.qpos_joint[s] for s in sides]))
    v_idx = jnp.asarray(np.concatenate([env.model.qvel_joint[s] for s in sides]))
    dt = float(env.dt)
    wn_a = _per_action(env, wn)
    params = {"kp": wn_a**2, "kd": 2.0 * _per_action(env, zeta) * wn_a,
              "lookahead": jnp.asarray(lookahead, jnp.float32)}

    def fn(params, obs, state):
        d = state.pipeline_state
        spec = state.info["spec"]
        phase = (state.info["step"] + params["lookahead"]) * dt / state.info["stride_time"]
        parts = [desired_state(env.desired, spec.desired_index, spec.desired_scale, phase)]
        if len(sides) == 2:  # the other leg's goal is the same pattern half a cycle later
            parts.append(desired_state(env.desired, spec.desired_index, spec.desired_scale, phase + 0.5))
        q_des, qd_des, qdd_des = (jnp.concatenate(x) for x in zip(*parts))
        if observed:  # the controller's sensors, not the simulator's state
            d = d.replace(qpos=d.qpos.at[q_idx].set(obs[i_ang]), qvel=d.qvel.at[v_idx].set(obs[i_vel]))
        q, qd = d.qpos[q_idx], d.qvel[v_idx]
        a_ref = qdd_des + params["kp"] * (q_des - q) + params["kd"] * (qd_des - qd)
        # The model's prediction: no exo or user command (muscles stay unexcited), torque probes.
        d0 = d.replace(ctrl=jnp.zeros_like(d.ctrl))
        tau = driver.computed_torque(m, d0, v_idx, a_ref, probe_nm)
        action = jnp.clip(tau / limit, -1.0, 1.0)
        return jnp.where(jnp.isfinite(action), action, 0.0)

    return Controller("computed-torque", fn, params)


def _member_params(pol: np_policy.Policy) -> dict:
    params = {
        "layers": [(jnp.asarray(k, jnp.float32), jnp.asarray(b, jnp.float32)) for k, b in pol.layers],
        "mean": jnp.asarray(pol.obs_mean, jnp.float32),
        "std": jnp.asarray(pol.obs_std, jnp.float32),
        "clip": jnp.asarray(pol.obs_clip, jnp.float32),
        "normalize": jnp.asarray(pol.normalize),
    }
    if pol.layer_norm:
        params["norms"] = [(jnp.asarray(s, jnp.float32), jnp.asarray(b, jnp.float32)) for s, b in pol.norms]
        params["ln_epsilon"] = jnp.asarray(pol.ln_epsilon, jnp.float32)
    if pol.prior is not None:
        params["prior"] = np_policy.prior_arrays(pol.prior, jnp, jnp.float32)
    return params


def policy_params(folder: str | Path) -> tuple[dict, np_policy.Policy | np_policy.Ensemble]:
    """Actor arrays (jnp) of an exported policy folder (DIR/policy), and the loaded numpy policy.

    An ensemble folder gives {"members": [one dict per member, with "obs_index" where the
    member reads a subset of the observation]}; the numpy `Ensemble` carries the ensemble's
    observation (size and layout: the widest member's).
    """
    pol = np_policy.load(folder)
    if isinstance(pol, np_policy.Ensemble):
        members = []
        for m, idx in zip(pol.members, pol.obs_index):
            members.append(_member_params(m) | ({} if idx is None else {"obs_index": jnp.asarray(idx, jnp.int32)}))
        return {"members": members}, pol
    return _member_params(pol), pol


def actor_forward(params: dict, obs: jax.Array) -> jax.Array:
    """The exported actor's deterministic action: exojax.policy's numpy forward in jnp (ensembles: the mean)."""
    if "members" in params:
        acts = [actor_forward(p, jnp.take(obs, p["obs_index"], axis=-1) if "obs_index" in p else obs)
                for p in params["members"]]
        return jnp.mean(jnp.stack(acts), axis=0)
    x = obs.astype(jnp.float32)
    normed = jnp.clip((x - params["mean"]) / params["std"], -params["clip"], params["clip"])
    x = jnp.where(params["normalize"], normed, x)
    for i, (kernel, bias) in enumerate(params["layers"][:-1]):
        x = x @ kernel + bias
        if "norms" in params:  # the same LayerNorm as the numpy loader's
            x = np_policy.layer_norm(x, *params["norms"][i], params["ln_epsilon"], jnp)
        x = jax.nn.relu(x)
    kernel, bias = params["layers"][-1]
    action = jnp.tanh(x @ kernel + bias)
    if "prior" in params:  # a residual policy: the same law as the numpy loader's
        action = np_policy.apply_prior(params["prior"], obs.astype(jnp.float32), action, jnp)
    return action


def policy_fn(params: dict, obs: jax.Array, state: Any) -> jax.Array:
    """The `policy` controller's function (params from `policy_params` / `policy_of`)."""
    return actor_forward(params, obs)


def _check_policy(env, pol: np_policy.Policy | np_policy.Ensemble, where: str) -> None:
    if pol.obs_size != env.observation_size or pol.action_size != env.action_size:
        raise ConfigError(f"{where}: policy maps {pol.obs_size} -> {pol.action_size}, the env has "
                          f"{env.observation_size} observations and {env.action_size} actions")
    layout = pol.observation_layout
    if layout is not None and [e["name"] for e in layout] != [e["name"] for e in env.observation_layout]:
        raise ConfigError(f"{where}/manifest.json: observation_layout differs from the env's layout")


def policy(env, folder: str | Path) -> Controller:
    """The exported policy in `folder`, checked against the env's observation layout."""
    params, pol = policy_params(folder)
    _check_policy(env, pol, str(folder))
    return Controller("policy", policy_fn, params)


def policy_of(env, pol: np_policy.Policy, where: str = "policy") -> Controller:
    """The `policy` controller of a policy held in memory (`exojax.policy.Policy(manifest, arrays)`,
    e.g. the actor of a training run between chunks), checked as `policy` checks a folder."""
    _check_policy(env, pol, where)
    return Controller("policy", policy_fn, _member_params(pol))


def mpc(env, settings: mpc_planner.Settings | None = None, *, policy_dir: str | Path | None = None) -> Controller:
    """Sampling MPC on `env` itself around the exported policy in `policy_dir`, or around zero action.

    Zero action is the driver alone on the impedance drive; on the torque drive it is no exo
    torque, so there a policy is required.
    """
    settings = mpc_planner.Settings() if settings is None else settings
    if policy_dir is None:
        if env.config.drive != "impedance":
            raise ConfigError("controller 'mpc' without a policy plans around zero action, which on the torque drive "
                              "is no exo torque: use env.drive = \"impedance\" or a run folder (its policy)")
        n = env.action_size
        nominal, params = (lambda p, obs: jnp.zeros((n,), obs.dtype)), {}
    else:
        params, pol = policy_params(policy_dir)
        _check_policy(env, pol, str(policy_dir))
        nominal = actor_forward
    return Controller("mpc", mpc_planner.make_fn(env, nominal, settings), {"nominal": params})


def env_config_for(name: str, config: env_config.EnvConfig) -> env_config.EnvConfig:
    """The env a controller is evaluated on: the run's, except zero (torque drive, the user alone)
    and the physics-rate baselines (the impedance driver's feedback set to the controller)."""
    if name not in NAMES:
        raise ConfigError(f"controller {name!r}: must be one of {', '.join(NAMES)}")
    if name == "zero":
        return dataclasses.replace(config, drive="torque")
    if name == "oracle" or (name in ("pd", "computed-torque") and config.drive == "impedance"):
        if name == "pd":
            drv = dataclasses.replace(config.driver, feedback=name)
        else:  # computed torque adds no damping of its own: the exo motors stay plain motors
            drv = dataclasses.replace(config.driver, feedback=name, damping="explicit")
        return dataclasses.replace(config, drive="impedance", residual=env_config.ResidualConfig(), driver=drv)
    return config


def make(name: str, env, *, policy_dir: str | Path | None = None,
         mpc_settings: mpc_planner.Settings | None = None) -> Controller:
    """Controller `name` (one of NAMES) for `env` (built from `env_config_for(name, ...)`), with its tuned defaults
    (`mpc_settings`: the planner of `mpc`, default `exojax.eval.mpc.Settings()`)."""
    if name in ("pd", "computed-torque", "oracle") and env.config.drive == "impedance":
        feedback = env.config.driver.feedback
        if feedback != name:
            raise ConfigError(f"controller {name!r} on the impedance drive needs env.driver.feedback = "
                              f"{name!r}, the env has {feedback!r} (use env_config_for)")
        n = env.action_size
        return Controller(name, lambda params, obs, state: jnp.zeros((n,), obs.dtype), {})
    if name == "oracle":
        raise ConfigError("controller 'oracle' runs on the impedance drive only (build its env with env_config_for)")
    if name == "zero":
        return zero(env)
    if name == "pd":
        return pd(env)
    if name == "computed-torque":
        return computed_torque(env)
    if name == "policy":
        if policy_dir is None:
            raise ConfigError("controller 'policy' needs a policy folder (DIR/policy)")
        return policy(env, policy_dir)
    if name == "mpc":
        return mpc(env, mpc_settings, policy_dir=policy_dir)
    raise ConfigError(f"controller {name!r}: must be one of {', '.join(NAMES)}")
