"""Run a protocol's episodes in MJX as one compiled program and collect per-episode results.

Every episode: `env.reset_to(spec, key)` then a `lax.scan` over the longest episode of the
batch; each episode stops counting after its own end (time limit or failure) and its state
is frozen there (no auto-reset), so the scan length only costs compute, never changes a
number. Episodes run as one SPMD program over the local devices of `vmap` over a batch (`Rollout`, built
once and callable with any controller params); the protocol is cut into equal batches (the
last one padded with repeats of its final episode, then dropped), so one program serves
every batch. Episode i's reset noise comes from `fold_in(PRNGKey(seed), i)`: results do not
depend on the batch size or device count.

Per episode (all degrees / N m / J, joints in the env's tracked order):
- `mae_<joint>_deg`: mean over the episode's steps of `metrics["abs_err_<joint>_deg"]`;
- `return`, `length` (steps done), `failure` (1 if the physics blew up);
- interaction: mean |exo torque| and |user torque| per joint; exo and user work per
  joint, net (sum tau * dq) and absolute (sum |tau * dq|), with dq the joint's change over
  the control step and tau the torque at its end (exact for the exo's held torque, a
  control-rate estimate for the user's PD torque, which varies over the substeps);
  `exo_share` = sum |exo torque| / (sum |exo| + sum |user|) over the affected leg;
- safety (`SAFETY`, per tracked joint, control-rate samples at the end of each step): peak
  |exo torque| (N m); RMS exo torque rate (N m/s, change between consecutive steps over
  control_dt); peak mechanical power |tau * qdot| (W); share of steps at the torque limit
  (|tau| >= 99.9 % of env.torque_limit); share of steps at a joint range limit (the joint
  beyond its mechanical range, where MuJoCo's limit constraint pushes back); the user's
  side of the interaction is `user_torque_<joint>_mean_abs` above;
- trajectories (length + 1 points from the reset, NaN after the end): angle, goal (deg)
  and exo torque (N m) of the tracked joints: the true ones, also where `env.randomize`
  delays and disturbs the observation; with `record_qpos`, the whole `qpos` too (to draw the
  model, `exojax.eval.render`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from exojax.eval.controllers import Controller
from exojax.eval.protocol import Protocol
from exojax.parallel import ENVS, make_mesh, spec, spmd
from exojax.sim.env import EpisodeSpec
from exojax.sim.observation import JOINTS, feature_indices

AT_LIMIT = 0.999  # |exo torque| at or above this share of env.torque_limit counts as at the limit
# Per-episode safety metrics, `<name>_<joint>` per tracked joint: (name, unit, what).
SAFETY = (
    ("exo_torque_peak", "N m", "peak |exo torque|"),
    ("exo_torque_rate_rms", "N m/s", "RMS exo torque rate"),
    ("exo_power_peak", "W", "peak |exo torque x joint velocity|"),
    ("at_torque_limit_share", "1", "share of steps at the torque limit"),
    ("at_joint_limit_share", "1", "share of steps at a joint range limit"),
)


@dataclass(frozen=True)
class RolloutResult:
    """Per-episode numbers (numpy, one entry per protocol episode) and trajectories."""

    metrics: dict[str, np.ndarray]  # name -> (E,) per episode
    angle_deg: np.ndarray  # (E, T + 1, J) tracked joint angles, NaN after the episode's end
    goal_deg: np.ndarray  # (E, T + 1, J) desired angles
    exo_torque: np.ndarray  # (E, T, J) N m
    joint_names: tuple[str, ...]
    qpos: np.ndarray | None = None  # (E, T + 1, nq) with record_qpos, NaN after the episode's end

    def episode_rows(self, rows: list[dict]) -> list[dict]:
        """Protocol rows (spec columns) extended with this rollout's per-episode metrics."""
        out = []
        for i, row in enumerate(rows):
            out.append({**row, **{k: float(v[i]) for k, v in self.metrics.items()}})
        return out


def specs_of(protocol: Protocol) -> EpisodeSpec:
    """The protocol's episodes as one batched EpisodeSpec (numpy leaves)."""
    return EpisodeSpec(
        desired_index=np.asarray(protocol.desired_index, np.int32),
        desired_scale=np.asarray(protocol.desired_scale, np.float32),
        baseline_index=np.asarray(protocol.baseline_index, np.int32),
        baseline_scale=np.asarray(protocol.baseline_scale, np.float32),
        kp=np.asarray(protocol.kp, np.float32),
        kd=np.asarray(protocol.kd, np.float32),
        user_torque_limit=np.asarray(protocol.user_torque_limit, np.float32),
    )


def episode_keys(seed: int, n: int) -> jax.Array:
    """Reset key of every episode: fold_in(PRNGKey(seed), i)."""
    base = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n, dtype=jnp.uint32))


def tracked_names(env) -> tuple[str, ...]:
    """hip, knee, ankle (affected leg), then `<joint>_other` when both legs are actuated."""
    names = list(JOINTS)
    if len(env.config.actuated_sides) == 2:
        names += [f"{j}_other" for j in JOINTS]
    return tuple(names)


def joint_ranges(env) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper mechanical limits (rad) of the tracked joints, in `tracked_names` order."""
    ranges = np.concatenate([env.model.joint_range[s] for s in env.config.actuated_sides])
    return ranges[:, 0], ranges[:, 1]


def safety_zeros(n_joints: int, xp: Any = jnp) -> dict[str, Any]:
    """The safety accumulators of one episode, all zero."""
    return {k: xp.zeros((n_joints,)) for k in ("peak_exo", "rate_sq", "rate_n", "peak_power", "at_tlim", "at_jlim")}


def safety_update(acc: dict[str, Any], exo: Any, prev_exo: Any, has_prev: Any, v: Any, q: Any,
                  ranges: tuple[np.ndarray, np.ndarray], limit: float, dt: float, live: Any,
                  xp: Any = jnp) -> dict[str, Any]:
    """The safety accumulators after one counted step (live 1) or an uncounted one (0); numpy or jnp."""
    rate = (exo - prev_exo) / dt
    at_limit = (xp.abs(exo) >= AT_LIMIT * limit).astype(exo.dtype)
    beyond = ((q < ranges[0]) | (q > ranges[1])).astype(exo.dtype)
    return {
        "peak_exo": xp.maximum(acc["peak_exo"], live * xp.abs(exo)),
        "rate_sq": acc["rate_sq"] + live * has_prev * rate**2,
        "rate_n": acc["rate_n"] + live * has_prev,
        "peak_power": xp.maximum(acc["peak_power"], live * xp.abs(exo * v)),
        "at_tlim": acc["at_tlim"] + live * at_limit,
        "at_jlim": acc["at_jlim"] + live * beyond,
    }


def make_episode_fn(env, controller_fn, length: int, *, record_qpos: bool = False):
    """f(params, spec, key) -> per-episode sums and per-step trajectories of one episode
    (with `record_qpos`, the model's qpos at every step as a fifth output)."""
    sides = env.config.actuated_sides
    i_ang = jnp.asarray(feature_indices(env.observation_layout, sides, "angle"))
    i_goal = jnp.asarray(feature_indices(env.observation_layout, sides, "goal"))
    joints = tracked_names(env)
    ranges = tuple(jnp.asarray(r, jnp.float32) for r in joint_ranges(env))
    limit, dt = float(env.config.torque_limit), float(env.dt)
    v_idx = jnp.asarray(np.concatenate([env.model.qvel_joint[s] for s in sides]))
    q_idx = jnp.asarray(np.concatenate([env.model.qpos_joint[s] for s in sides]))

    def truth(s):
        """Angle and goal (rad) of the tracked joints: the observation's, or the true ones where
        `env.randomize` may delay and disturb it (the same numbers when it is off)."""
        if env.config.randomize.enabled:
            q, _, goal = env.tracked_truth(s)
            return q, goal
        return s.obs[i_ang], s.obs[i_goal]

    def episode(params, spec, key):
        s0 = env.reset_to(spec, key)
        zeros = lambda n: jnp.zeros((n,), jnp.float32)  # noqa: E731
        nj = len(joints)
        acc0 = {"steps": jnp.zeros(()), "return": jnp.zeros(()), "failure": jnp.zeros(()),
                "abs_err": zeros(nj), "abs_exo": zeros(nj), "abs_user": zeros(3),
                "exo_work": zeros(nj), "exo_abs_work": zeros(nj), "user_work": zeros(3), "user_abs_work": zeros(3),
                **safety_zeros(nj)}

        def body(carry, _):
            s, alive, acc, prev_exo, has_prev = carry
            action = controller_fn(params, s.obs, s)
            s1 = env.step(s, action)
            live = alive.astype(jnp.float32)
            m = s1.metrics
            err = jnp.stack([m[f"abs_err_{j}_deg"] for j in joints])
            exo = jnp.stack([m[f"exo_torque_{j}"] for j in joints])
            user = jnp.stack([m[f"user_torque_{j}"] for j in JOINTS])
            (q0, _), (q1, goal1) = truth(s), truth(s1)
            dq = jnp.where(m["failure"] > 0, 0.0, q1 - q0)
            counted = live * (1.0 - m["failure"])  # a failing step's metrics are zeroed by the env
            d1 = s1.pipeline_state
            safety = safety_update(acc, exo, prev_exo, has_prev, d1.qvel[v_idx], d1.qpos[q_idx], ranges, limit, dt,
                                   counted)
            acc = {
                # a failing step's errors are zeroed by the env: do not count it in the mean
                "steps": acc["steps"] + live * (1.0 - m["failure"]),
                "return": acc["return"] + live * s1.reward,
                "failure": jnp.maximum(acc["failure"], live * m["failure"]),
                "abs_err": acc["abs_err"] + live * err,
                "abs_exo": acc["abs_exo"] + live * jnp.abs(exo),
                "abs_user": acc["abs_user"] + live * jnp.abs(user),
                "exo_work": acc["exo_work"] + live * exo * dq,
                "exo_abs_work": acc["exo_abs_work"] + live * jnp.abs(exo * dq),
                "user_work": acc["user_work"] + live * user * dq[:3],
                "user_abs_work": acc["user_abs_work"] + live * jnp.abs(user * dq[:3]),
                **safety,
            }
            nan = jnp.where(alive, 0.0, jnp.nan)
            out = (jnp.rad2deg(q1) + nan, jnp.rad2deg(goal1) + nan, exo + nan)
            if record_qpos:
                out += (s1.pipeline_state.qpos + nan,)
            # Freeze a finished episode: later steps neither count nor move it.
            s_next = jax.tree_util.tree_map(lambda a, b: jnp.where(alive, a, b), s1, s)
            alive_next = alive & (s1.done == 0)
            return (s_next, alive_next, acc, exo, jnp.ones(())), out

        carry0 = (s0, jnp.asarray(True), acc0, zeros(nj), jnp.zeros(()))
        (_, _, acc, _, _), traj = jax.lax.scan(body, carry0, None, length=length)
        q_start, goal_start = truth(s0)
        ang = jnp.concatenate([jnp.rad2deg(q_start)[None], traj[0]])
        goal = jnp.concatenate([jnp.rad2deg(goal_start)[None], traj[1]])
        if record_qpos:
            return acc, ang, goal, traj[2], jnp.concatenate([s0.pipeline_state.qpos[None], traj[3]])
        return acc, ang, goal, traj[2]

    return episode


def _summarise(acc: dict[str, np.ndarray], joints: tuple[str, ...]) -> dict[str, np.ndarray]:
    n = np.maximum(acc["steps"], 1.0)
    out: dict[str, np.ndarray] = {}
    for i, j in enumerate(joints):
        out[f"mae_{j}_deg"] = acc["abs_err"][:, i] / n
    out["return"] = acc["return"]
    out["length"] = acc["steps"]
    out["failure"] = acc["failure"]
    for i, j in enumerate(joints):
        out[f"exo_torque_{j}_mean_abs"] = acc["abs_exo"][:, i] / n
    for i, j in enumerate(JOINTS):
        out[f"user_torque_{j}_mean_abs"] = acc["abs_user"][:, i] / n
    for i, j in enumerate(joints):
        out[f"exo_work_{j}_j"] = acc["exo_work"][:, i]
        out[f"exo_abs_work_{j}_j"] = acc["exo_abs_work"][:, i]
    for i, j in enumerate(JOINTS):
        out[f"user_work_{j}_j"] = acc["user_work"][:, i]
        out[f"user_abs_work_{j}_j"] = acc["user_abs_work"][:, i]
    exo_sum, user_sum = acc["abs_exo"][:, :3].sum(1), acc["abs_user"].sum(1)
    out["exo_share"] = exo_sum / np.maximum(exo_sum + user_sum, 1e-9)
    values = {"exo_torque_peak": acc["peak_exo"],
              "exo_torque_rate_rms": np.sqrt(acc["rate_sq"] / np.maximum(acc["rate_n"], 1.0)),
              "exo_power_peak": acc["peak_power"],
              "at_torque_limit_share": acc["at_tlim"] / n[:, None], "at_joint_limit_share": acc["at_jlim"] / n[:, None]}
    for name, _, _ in SAFETY:
        for i, j in enumerate(joints):
            out[f"{name}_{j}"] = values[name][:, i]
    return out


class Rollout:
    """The batched rollout of a fixed set of episodes, prepared once and run with any controller params.

    One SPMD program (`exojax.parallel.spmd`) of `vmap` of the episode over this process's
    devices, built here and kept: every call with same-shaped
    params reuses the compiled program (the training-time validation calls it after every
    evaluation point with the actor of the moment). `trace_count` says how often the
    episode was traced (1 after any number of calls with same-shaped params).
    """

    def __init__(self, env, controller_fn: Callable, specs: EpisodeSpec, *, seed: int, batch_size: int = 200,
                 params_per_episode: bool = False, devices: list | None = None, length: int | None = None,
                 key_index: np.ndarray | None = None, record_qpos: bool = False) -> None:
        n = int(np.shape(specs.desired_index)[0])
        if n == 0:
            raise ValueError("no episodes to run")
        devices = list(devices) if devices is not None else jax.local_devices()
        self.n, self.n_dev, self.specs = n, len(devices), specs
        if length is None:
            length = int(np.max(np.asarray(env.episode_lengths)[np.asarray(specs.desired_index)]))
        self.per_dev = -(-min(batch_size, n) // self.n_dev)
        self.batch = self.per_dev * self.n_dev
        self.joints = tracked_names(env)
        self.params_per_episode = params_per_episode
        self._traces = [0]

        def counted(params, obs, state):
            self._traces[0] += 1  # Python side effect: runs once per trace, never per step
            return controller_fn(params, obs, state)

        episode = jax.vmap(make_episode_fn(env, counted, length, record_qpos=record_qpos),
                           in_axes=(0 if params_per_episode else None, 0, 0))

        def block(params: Any, specs: Any, keys: Any) -> Any:  # one device's batch: drop / restore its axis
            first = lambda tree: jax.tree_util.tree_map(lambda x: x[0], tree)  # noqa: E731
            out = episode(first(params) if params_per_episode else params, first(specs), first(keys))
            return jax.tree_util.tree_map(lambda x: x[None], out)

        # This process's devices only: an evaluation is one process's work, also in a multi-process run.
        p_spec = spec(ENVS) if params_per_episode else spec()
        self._fn = spmd(block, make_mesh(self.n_dev, 1, devices), in_specs=(p_spec, spec(ENVS), spec(ENVS)),
                        out_specs=spec(ENVS))
        key_index = np.arange(n) if key_index is None else np.asarray(key_index)
        self.keys = np.asarray(episode_keys(seed, int(key_index.max()) + 1))[key_index]

    @property
    def trace_count(self) -> int:
        """Traces of the episode function so far."""
        return self._traces[0]

    def __call__(self, params: Any, progress: Callable[[int, int], None] | None = None) -> RolloutResult:
        """Every episode with controller `params` (a leading episode axis with `params_per_episode`)."""
        n, batch = self.n, self.batch
        chunks = []
        for start in range(0, n, batch):
            idx = np.arange(start, start + batch)
            idx = np.minimum(idx, n - 1)  # pad the last batch with repeats, dropped below
            shard = lambda x, idx=idx: np.asarray(x)[idx].reshape((self.n_dev, self.per_dev) + np.shape(x)[1:])  # noqa: E731
            p = jax.tree_util.tree_map(shard, params) if self.params_per_episode else params
            out = self._fn(p, jax.tree_util.tree_map(shard, self.specs), shard(self.keys))
            out = jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((batch,) + x.shape[2:]), out)
            take = min(batch, n - start)
            chunks.append(jax.tree_util.tree_map(lambda x, take=take: x[:take], out))
            if progress is not None:
                progress(start + take, n)
        acc, ang, goal, exo, *qpos = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *chunks)
        acc = {k: np.asarray(v, np.float64) for k, v in acc.items()}
        return RolloutResult(metrics=_summarise(acc, self.joints), angle_deg=ang, goal_deg=goal, exo_torque=exo,
                             joint_names=self.joints, qpos=qpos[0] if qpos else None)


def run_specs(env, controller: Controller, specs: EpisodeSpec, *, seed: int, batch_size: int = 200,
              params_per_episode: bool = False, devices: list | None = None,
              length: int | None = None, params: Any = None,
              key_index: np.ndarray | None = None, record_qpos: bool = False,
              progress: Callable[[int, int], None] | None = None) -> RolloutResult:
    """Roll out every episode of `specs` (batched EpisodeSpec, numpy leaves) with `controller`.

    `params` replaces the controller's own params; with `params_per_episode` they carry a
    leading episode axis (a gain search), otherwise all episodes share them. `key_index`:
    episode e resets with key fold_in(PRNGKey(seed), key_index[e]) (default e), so repeats of
    one episode under several controllers can start from the same state. `record_qpos`: keep
    every step's qpos (`RolloutResult.qpos`). `progress(done, n)` is called after every batch.
    (`Rollout` keeps the program for repeated calls.)
    """
    rollout = Rollout(env, controller.fn, specs, seed=seed, batch_size=batch_size,
                      params_per_episode=params_per_episode, devices=devices, length=length, key_index=key_index,
                      record_qpos=record_qpos)
    return rollout(controller.params if params is None else params, progress)


def run_protocol(env, protocol: Protocol, controller: Controller, *, seed: int, batch_size: int = 200,
                 devices: list | None = None, progress: Callable[[int, int], None] | None = None) -> RolloutResult:
    """All episodes of `protocol` on `env` (whose desired set must be `protocol.patterns`)."""
    if list(env.desired_set.names) != list(protocol.patterns.names):
        raise ValueError("the env's desired set is not the protocol's pattern set: build the env with "
                         "desired=protocol.patterns")
    return run_specs(env, controller, specs_of(protocol), seed=seed, batch_size=batch_size, devices=devices,
                     progress=progress)


def per_episode_params(params: Any, n: int) -> Any:
    """Broadcast shared controller params to a leading episode axis of length n."""
    return jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)), params)
