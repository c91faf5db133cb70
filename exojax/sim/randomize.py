"""Domain randomisation (`env.randomize`): the per-episode draws and what they change, numpy and jnp alike.

Both twins (`exojax.sim.env` in MJX, `exojax.sim.native` in native MuJoCo) call the same pure
functions with their array module `xp`: `draw` maps a vector of uniforms from the episode's key
to a `Randomization`, `model_fields` maps one to the MjModel fields of that episode, and
`noisy` / `push` are the observation's sensor noise and delay line. MJX keeps the model pytree
and replaces the randomised fields with per-env arrays inside the vmapped step (the same as
vmapping `mjx.Model` with `in_axes` over those fields); native MuJoCo writes the same values
into its MjModel at reset. The keyed draws themselves (`uniforms`, `sensor_noise`) are
jax.random, which the native twin runs on the host with the MJX episode's key, so an episode
has the same draws in both engines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from exojax.gait import JOINTS
from exojax.sim.env_config import EnvConfig

# fold_in constants: own key streams, so switching randomisation on leaves every other draw as it was.
DRAW_FOLD = 0xD0A1  # per-episode draws, from the spec key (`ExoGaitEnv.sample_spec`)
NOISE_FOLD = 0x5E45  # per-step sensor noise, from the step's key
DEG = float(np.pi / 180.0)
N_HINGES = 6  # hip, knee, ankle of the affected leg, then of the other leg
MODEL_FIELDS = ("body_mass", "body_inertia", "dof_damping", "dof_frictionloss", "dof_armature", "geom_friction",
                "actuator_ctrlrange", "actuator_forcerange")


@struct.dataclass
class Randomization:
    """One episode's randomisation (scalars or small arrays; arrays of them under vmap).

    The hinge order is the affected leg's hip, knee, ankle, then the other leg's; `torque_scale`
    follows the action order (actuated joints).
    """

    mass_scale: jax.Array  # (n_bodies,) per segment body, world excluded
    damping_scale: jax.Array  # (6,) per hinge
    frictionloss_scale: jax.Array  # (6,)
    armature_scale: jax.Array  # (6,)
    floor_friction_scale: jax.Array  # ()
    torque_scale: jax.Array  # (n_actuated,) command -> applied
    obs_delay: jax.Array  # () int32, control steps
    action_delay: jax.Array  # () int32, control steps
    angle_noise: jax.Array  # () SD, rad
    velocity_noise: jax.Array  # () SD, rad/s
    user_gain_scale: jax.Array  # () on the user's kp and kd
    user_torque_scale: jax.Array  # () on the user's torque limit and actuator range
    spasticity_gain: jax.Array  # () N m s / rad, [env.user] value unless an evaluation sets one
    perturbation_torque: jax.Array  # () N m peak of a pulse, likewise


def sizes(mj_model: mujoco.MjModel, config: EnvConfig) -> tuple[int, int]:
    """(segment bodies, actuated exo motors) of a model: the shapes of a Randomization's arrays."""
    return mj_model.nbody - 1, 3 * len(config.actuated_sides)


def n_uniforms(n_bodies: int, n_act: int) -> int:
    """How many uniforms `draw` consumes."""
    return n_bodies + 3 * N_HINGES + 1 + n_act + 6


def uniforms(key: jax.Array, n_bodies: int, n_act: int) -> jax.Array:
    """The episode's uniforms in [0, 1), from its spec key (jax.random: the same on host and device)."""
    return jax.random.uniform(jax.random.fold_in(key, DRAW_FOLD), (n_uniforms(n_bodies, n_act),))


def draw(u: Any, config: EnvConfig, n_bodies: int, n_act: int, xp: Any) -> Randomization:
    """The Randomization of uniforms `u` (`uniforms`) under `config.randomize`; pure, numpy or jnp."""
    r = config.randomize
    parts, at = [], 0
    for n in (n_bodies, N_HINGES, N_HINGES, N_HINGES, 1, n_act, 1, 1, 1, 1, 1, 1):
        parts.append(u[at:at + n])
        at += n
    lerp = lambda lohi, x: lohi[0] + (lohi[1] - lohi[0]) * x  # noqa: E731 (low = high: exactly low)

    def steps(name: str, x: Any) -> Any:
        lo, hi = config.delay_steps(name)
        # float32 in both twins, so the whole number drawn is the same
        k = xp.floor(xp.asarray(x, dtype=xp.float32) * xp.float32(hi - lo + 1))
        return (lo + xp.minimum(k, hi - lo)).astype(xp.int32)[0]

    user = config.user
    return Randomization(
        mass_scale=lerp(r.mass_scale_range, parts[0]),
        damping_scale=lerp(r.damping_scale_range, parts[1]),
        frictionloss_scale=lerp(r.frictionloss_scale_range, parts[2]),
        armature_scale=lerp(r.armature_scale_range, parts[3]),
        floor_friction_scale=lerp(r.floor_friction_scale_range, parts[4])[0],
        torque_scale=lerp(r.torque_scale_range, parts[5]),
        obs_delay=steps("obs_latency_range", parts[6]),
        action_delay=steps("control_delay_range", parts[7]),
        angle_noise=lerp(r.angle_noise_deg_range, parts[8])[0] * DEG,
        velocity_noise=lerp(r.velocity_noise_deg_s_range, parts[9])[0] * DEG,
        user_gain_scale=lerp(r.user_gain_scale_range, parts[10])[0],
        user_torque_scale=lerp(r.user_torque_scale_range, parts[11])[0],
        spasticity_gain=xp.asarray(user.spasticity_gain, dtype=u.dtype),
        perturbation_torque=xp.asarray(user.perturbation_torque, dtype=u.dtype),
    )


def nominal(config: EnvConfig, n_bodies: int, n_act: int, xp: Any, dtype: Any = np.float32) -> Randomization:
    """The Randomization of the nominal env (every scale 1, no delay, no noise; [env.user] spasticity and pulses)."""
    one = lambda n: xp.ones((n,), dtype=dtype)  # noqa: E731
    scalar = lambda v: xp.asarray(v, dtype=dtype)  # noqa: E731
    zero_steps = xp.asarray(0, dtype=xp.int32)
    return Randomization(
        mass_scale=one(n_bodies), damping_scale=one(N_HINGES), frictionloss_scale=one(N_HINGES),
        armature_scale=one(N_HINGES), floor_friction_scale=scalar(1.0), torque_scale=one(n_act),
        obs_delay=zero_steps, action_delay=zero_steps, angle_noise=scalar(0.0), velocity_noise=scalar(0.0),
        user_gain_scale=scalar(1.0), user_torque_scale=scalar(1.0),
        spasticity_gain=scalar(config.user.spasticity_gain),
        perturbation_torque=scalar(config.user.perturbation_torque),
    )


@dataclass(frozen=True)
class FieldIndex:
    """Where each randomised factor goes in the model's arrays (host-side numpy)."""

    hinge_of_dof: np.ndarray  # (nv,) hinge slot of each dof, 0 where none
    is_hinge: np.ndarray  # (nv,) bool
    friction_mask: np.ndarray  # (ngeom, 3) bool: the sliding friction of the floor and the foot spheres
    user_mask: np.ndarray  # (nu, 2) bool: the user's torque actuators


def field_index(model: Any, config: EnvConfig) -> FieldIndex:
    """The FieldIndex of an `ExoModel` for `config` (affected leg's hinges first)."""
    m = model.mj_model
    sides = (config.affected_side, config.other_side)
    hinge = np.concatenate([model.qvel_joint[s] for s in sides])
    of_dof = np.zeros(m.nv, np.int32)
    of_dof[hinge] = np.arange(N_HINGES)
    is_hinge = np.zeros(m.nv, bool)
    is_hinge[hinge] = True
    geoms = np.concatenate([[model.floor_geom], model.foot_geoms["r"], model.foot_geoms["l"]])
    friction = np.zeros((m.ngeom, 3), bool)
    friction[geoms, 0] = True
    user = np.zeros((m.nu, 2), bool)
    user[np.concatenate([model.user_actuator[s] for s in sides])] = True
    return FieldIndex(of_dof, is_hinge, friction, user)


def model_fields(nominal_fields: dict[str, Any], rand: Randomization, index: FieldIndex, xp: Any) -> dict[str, Any]:
    """The randomised values of `MODEL_FIELDS` from their nominal values; pure, numpy or jnp."""
    f = nominal_fields
    body = xp.concatenate([xp.ones((1,), dtype=rand.mass_scale.dtype), rand.mass_scale])  # world stays
    per_dof = lambda s: xp.where(index.is_hinge, s[index.hinge_of_dof], 1.0)  # noqa: E731
    user = xp.where(index.user_mask, rand.user_torque_scale, 1.0)
    return {
        "body_mass": f["body_mass"] * body,
        "body_inertia": f["body_inertia"] * body[:, None],
        "dof_damping": f["dof_damping"] * per_dof(rand.damping_scale),
        "dof_frictionloss": f["dof_frictionloss"] * per_dof(rand.frictionloss_scale),
        "dof_armature": f["dof_armature"] * per_dof(rand.armature_scale),
        "geom_friction": f["geom_friction"] * xp.where(index.friction_mask, rand.floor_friction_scale, 1.0),
        "actuator_ctrlrange": f["actuator_ctrlrange"] * user,
        "actuator_forcerange": f["actuator_forcerange"] * user,
    }


def noise_matrices(layout: list[dict[str, str]], config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """(M_q, M_v), (n_obs, 6) each: obs + M_q @ angle_noise + M_v @ velocity_noise is the noisy
    observation (hinge slots as in Randomization; an error gets minus its angle's noise)."""
    names = {e["name"]: i for i, e in enumerate(layout)}
    m_q, m_v = np.zeros((len(layout), N_HINGES)), np.zeros((len(layout), N_HINGES))
    sides = (config.affected_side, config.other_side)
    for slot in range(N_HINGES):
        joint = f"{JOINTS[slot % 3]}_{sides[slot // 3]}"
        for feat, mat, sign in (("angle", m_q, 1.0), ("error", m_q, -1.0), ("velocity", m_v, 1.0),
                                ("exo_velocity", m_v, 1.0)):
            if f"{joint}.{feat}" in names:
                mat[names[f"{joint}.{feat}"], slot] = sign
    return m_q.astype(np.float32), m_v.astype(np.float32)


def sensor_noise(key: jax.Array) -> jax.Array:
    """Standard normal (2, 6) of one observation (angles, velocities per hinge slot), from the step's key."""
    return jax.random.normal(jax.random.fold_in(key, NOISE_FOLD), (2, N_HINGES))


def noisy(obs: Any, z: Any, rand: Randomization, m_q: np.ndarray, m_v: np.ndarray) -> Any:
    """The observation with sensor noise: z (2, 6) standard normal scaled by the episode's SDs."""
    return obs + m_q @ (rand.angle_noise * z[0]) + m_v @ (rand.velocity_noise * z[1])


def push(line: Any, x: Any, xp: Any) -> Any:
    """A delay line with `x` as its newest entry (index 0) and the oldest dropped."""
    return xp.concatenate([x[None], line[:-1]], axis=0)


def nominal_fields_of(mj_model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """The `MODEL_FIELDS` of an MjModel (copies)."""
    return {k: np.array(getattr(mj_model, k)) for k in MODEL_FIELDS}


def apply_mjx(mjx_model: Any, rand: Randomization, index: FieldIndex) -> Any:
    """The mjx.Model of one episode: the pytree with its randomised fields replaced (per env under vmap)."""
    nominal_fields = {k: getattr(mjx_model, k) for k in MODEL_FIELDS}
    return mjx_model.replace(**model_fields(nominal_fields, rand, index, jnp))
