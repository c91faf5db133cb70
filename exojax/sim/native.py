"""The exo gait env in native MuJoCo + numpy: the sim-to-sim twin of `exojax.sim.env`.

Same model (the very MjModel MJX runs, `driver.driven_model`), same control step (exo torque
held for `n_substeps` physics steps, or the impedance driver's law at every physics step; the
user's PD toward their targets recomputed every `user.update_dt`), same observation layout,
reward, metrics and episode specs; float64 throughout (MJX runs float32). It lets an exported
numpy policy (`exojax.policy.load`) drive the plain MuJoCo that users take away, and checks
that what was learnt in MJX holds there.

Episode specs are `exojax.sim.env.EpisodeSpec`-like objects of scalars (or plain dicts
with the same keys). `reset_to(spec, noise_q, noise_v)` takes the reset noise explicitly
(degrees already converted: radians and rad/s, (6,) each, affected leg first), so an
episode can start from exactly the state MJX drew; `reset_noise` draws it as the MJX env
does from a jax key (a host-side copy of the same formula). Random torque perturbations
(`user.perturbation_torque > 0`) are drawn from a numpy generator here: same distribution
as MJX, not the same pulses.

Domain randomisation (`env.randomize`): a spec's `rand` (the MJX draws, or `draw_randomization`
of the same spec key: the same values) is written into this env's own copy of the MjModel at
reset (`exojax.sim.randomize.model_fields`, the function MJX uses), and the delay lines and the
sensor noise run as in MJX. Given the MJX episode's reset key (`reset_to(..., key=)`), the
sensor noise is MJX's, draw for draw (jax.random on the host); without it, a numpy generator's.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import jax
import mujoco
import numpy as np

from exojax import gait
from exojax.config import ConfigError
from exojax.gait.table import N_SEGMENTS, spline_coefficients
from exojax.sim import driver
from exojax.sim import randomize as R
from exojax.sim.env_config import EnvConfig
from exojax.sim.model import ExoModel, build_model, foot_vertical_force_native
from exojax.sim.observation import JOINTS, ObservedEnv, finish_observation, observation_layout

SPEC_FIELDS = ("desired_index", "desired_scale", "baseline_index", "baseline_scale", "kp", "kd", "user_torque_limit")


class _Table:
    """Host-side periodic-spline lookup of a pattern set (same splines as gait.GaitTable)."""

    def __init__(self, patterns: gait.PatternSet):
        self.coef = np.stack([spline_coefficients(p.angles_deg) for p in patterns])  # (P, 100, 4, 3)
        self.stride_time = np.asarray([p.stride_time_s for p in patterns], np.float64)
        dense = np.linspace(0.0, 1.0, 2000, endpoint=False)
        q = np.stack([self._eval(i, dense) for i in range(len(patterns))])  # (P, D, 3)
        self.q_min, self.q_max = q.min(axis=1), q.max(axis=1)

    def _eval(self, index: int, phase: np.ndarray) -> np.ndarray:
        u = np.mod(phase, 1.0) * N_SEGMENTS
        k = np.clip(np.floor(u).astype(int), 0, N_SEGMENTS - 1)
        t = (u - k)[..., None]
        c = self.coef[index, k]
        return c[..., 0, :] + t * (c[..., 1, :] + t * (c[..., 2, :] + t * c[..., 3, :]))

    def lookup(self, index: int, phase: float) -> tuple[np.ndarray, np.ndarray]:
        """Angle (3,) rad and velocity (3,) rad/s at `phase` (cycles)."""
        u = float(np.mod(phase, 1.0)) * N_SEGMENTS
        k = min(max(int(np.floor(u)), 0), N_SEGMENTS - 1)
        t = u - k
        c = self.coef[index, k]
        q = c[0] + t * (c[1] + t * (c[2] + t * c[3]))
        dq = c[1] + t * (2.0 * c[2] + t * 3.0 * c[3])
        return q, dq * (N_SEGMENTS / self.stride_time[index])

    def acceleration(self, index: int, phase: float) -> np.ndarray:
        """Angular acceleration (3,) rad/s^2 at `phase` (the spline's second derivative)."""
        u = float(np.mod(phase, 1.0)) * N_SEGMENTS
        k = min(max(int(np.floor(u)), 0), N_SEGMENTS - 1)
        c = self.coef[index, k]
        return (2.0 * c[2] + 6.0 * c[3] * (u - k)) * (N_SEGMENTS / self.stride_time[index]) ** 2


def tracking_reward_np(q, q_des, pmin, pmax, *, w_tracking, w_band, joint_weights, band):
    """numpy copy of `exojax.sim.reward.tracking_reward`: (reward, tracking part, band part)."""
    jw = np.asarray(joint_weights, np.float64)
    f = -np.abs(q - q_des)
    g = -np.maximum(q - (pmax + band), 0.0) - np.maximum((pmin - band) - q, 0.0)
    tracking, band_part = w_tracking * np.sum(jw * f), w_band * np.sum(jw * g)
    return tracking + band_part, tracking, band_part


def _spec_value(spec: Any, name: str) -> float:
    v = spec[name] if isinstance(spec, dict) else getattr(spec, name)
    return float(np.asarray(v))


class NativeExoGaitEnv(ObservedEnv):
    """One env in native MuJoCo. `reset_to` -> obs; `step(action)` -> (obs, reward, done, metrics)."""

    def __init__(self, config: EnvConfig = EnvConfig(), *, model: ExoModel | None = None,
                 desired: gait.PatternSet | None = None, baseline: gait.PatternSet | None = None,
                 perturbation_seed: int = 0):
        self.config = config
        self.model = model if model is not None else build_model(config.model)
        self.desired_set = desired if desired is not None else gait.load_set(config.desired_set)
        self.baseline_set = baseline if baseline is not None else gait.load_set(config.baseline_set)
        self.desired = _Table(self.desired_set)
        self.baseline = _Table(self.baseline_set)
        m = self.model
        self._exo_act = np.concatenate([m.exo_actuator[s] for s in config.actuated_sides])
        self.mj_model = driver.driven_model(m.mj_model, self._exo_act, config)  # as the MJX env steps
        self.data = mujoco.MjData(self.mj_model)
        self.control_dt = float(self.model.cfg.control_dt)
        self.physics_dt = float(self.model.cfg.physics_dt)
        self.n_substeps = int(self.model.n_substeps)
        self._user_every = config.user_substeps
        self._drv_kp, self._drv_kd = driver.joint_gains(config)
        if config.drive == "impedance" and config.driver.feedback != "pd":
            raise ConfigError(f"env.driver.feedback = {config.driver.feedback!r}: the native twin runs the "
                              "driver's PD law only (computed torque at physics rate is MJX-only)")
        self.episode_lengths = np.rint(self.desired.stride_time / self.control_dt).astype(np.int32)
        aff, oth = config.affected_side, config.other_side
        self._sides = config.actuated_sides
        self._q_aff, self._v_aff = m.qpos_joint[aff], m.qvel_joint[aff]
        self._q_oth, self._v_oth = m.qpos_joint[oth], m.qvel_joint[oth]
        self._user_aff, self._user_oth = m.user_actuator[aff], m.user_actuator[oth]
        self._layout = observation_layout(config)
        self._foot_aff = 0 if aff == "r" else 1
        self._harness = config.model.pelvis == "harness"
        if self._harness:
            self._pelvis_z = int(m.pelvis_qpos[1])
            self._foot_geoms = np.concatenate([m.foot_geoms["r"], m.foot_geoms["l"]])
            self._foot_radius = self.mj_model.geom_size[self._foot_geoms, 0]
        self._pert_rng = np.random.default_rng(perturbation_seed)
        self._randomized = config.randomize.enabled
        self.nominal_mj_model = self.mj_model  # what model-based controllers assume
        if self._randomized:  # an own copy to write each episode's values into, and the nominal ones
            self.mj_model = copy.deepcopy(self.mj_model)
            self.data = mujoco.MjData(self.mj_model)
            self._nominal = R.nominal_fields_of(self.mj_model)
            self._rand_sizes = R.sizes(self.mj_model, config)
            self._rand_index = R.field_index(m, config)
            self._noise_mq, self._noise_mv = R.noise_matrices(self._layout, config)
            self._obs_line_n = config.delay_steps("obs_latency_range")[1] + 1
            self._act_line_n = max(config.delay_steps("control_delay_range")[1], 1)
            self._noise_rng = np.random.default_rng(perturbation_seed + 1)
        self.rand: R.Randomization | None = None
        self.spec: dict[str, float] = {}
        self.step_count = 0

    # ------------------------------------------------------------------ interface
    def episode_length(self) -> int:
        """Control steps of the current episode."""
        return int(self.episode_lengths[int(self.spec["desired_index"])])

    # ------------------------------------------------------------------ episodes
    def draw_randomization(self, spec_key: Any) -> R.Randomization:
        """The randomisation `ExoGaitEnv.sample_spec(spec_key)` draws (same uniforms, numpy float64)."""
        u = np.asarray(R.uniforms(spec_key, *self._rand_sizes), np.float64)
        return R.draw(u, self.config, *self._rand_sizes, np)

    def reset_to(self, spec: Any, noise_q: np.ndarray | None = None, noise_v: np.ndarray | None = None, *,
                 key: Any = None) -> np.ndarray:
        """Start episode `spec` at the desired first frame plus the given noise (zero if None).

        `key`: the MJX episode's reset key (`ExoGaitEnv.reset_to(spec, key)`), for MJX's sensor noise.
        """
        self.spec = {k: _spec_value(spec, k) for k in SPEC_FIELDS}
        self._reset_randomization(spec, key)
        self.spec["desired_index"] = int(self.spec["desired_index"])
        self.spec["baseline_index"] = int(self.spec["baseline_index"])
        nq = np.zeros(6) if noise_q is None else np.asarray(noise_q, np.float64)
        nv = np.zeros(6) if noise_v is None else np.asarray(noise_v, np.float64)
        d = self.data
        mujoco.mj_resetData(self.mj_model, d)
        g_aff, g_oth, v_aff, v_oth = self._goals(0.0)
        if len(self._sides) == 2:  # the other leg is tracked too: start it on its own goal (as MJX)
            goal, vel = self._tracked_goal(0.0)
            g_oth, v_oth = goal[3:], vel[3:]
        d.qpos[self._q_aff] = g_aff + nq[:3]
        d.qpos[self._q_oth] = g_oth + nq[3:]
        d.qvel[self._v_aff] = v_aff + nv[:3]
        d.qvel[self._v_oth] = v_oth + nv[3:]
        if self._harness:
            mujoco.mj_kinematics(self.mj_model, d)
            bottom = np.min(d.geom_xpos[self._foot_geoms, 2] - self._foot_radius)
            d.qpos[self._pelvis_z] -= bottom
        mujoco.mj_forward(self.mj_model, d)  # actuator_force etc. of the initial state
        d.actuator_force[:] = 0.0  # MJX's fresh data carries zero actuator force at reset
        self.step_count = 0
        self._qacc = np.zeros(3 * len(self._sides))
        self._pert_torque, self._pert_left = np.zeros(3), np.zeros(3, np.int64)
        self.failed = False
        obs = self._observe(0.0)
        if self.rand is None:
            return obs
        first = R.noisy(obs, self._sensor_noise(self._key), self.rand, self._noise_mq, self._noise_mv)
        self._obs_line = np.tile(first[None], (self._obs_line_n, 1))
        self._action_line = np.zeros((self._act_line_n, self.action_size))
        return self._obs_line[int(self.rand.obs_delay)].copy()

    def _reset_randomization(self, spec: Any, key: Any) -> None:
        """This episode's draws (the spec's, or nominal) into the model; the key chain of MJX's noise."""
        rand = spec.get("rand") if isinstance(spec, dict) else getattr(spec, "rand", None)
        if not self._randomized:
            if rand is not None:
                raise ValueError("the episode spec carries randomisation draws but env.randomize is off")
            return
        if rand is None:
            rand = R.nominal(self.config, *self._rand_sizes, np, np.float64)
        self.rand = R.Randomization(**{f: np.asarray(getattr(rand, f), np.int32 if f.endswith("delay") else np.float64)
                                       for f in (x.name for x in dataclasses.fields(R.Randomization))})
        for name, value in R.model_fields(self._nominal, self.rand, self._rand_index, np).items():
            getattr(self.mj_model, name)[:] = value
        # MJX: info["rng"] = split(key, 3)[2] at reset, split again every step
        self._key = None if key is None else jax.random.split(key, 3)[2]

    def _sensor_noise(self, key: Any) -> np.ndarray:
        """Standard normal (2, 6): MJX's draw for `key`, or the numpy generator's without one."""
        if key is None:
            return self._noise_rng.standard_normal((2, R.N_HINGES))
        return np.asarray(R.sensor_noise(key), np.float64)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, dict[str, float]]:
        """One control step; returns (obs, reward, done, metrics) as the MJX env's State fields."""
        c, s, d, m = self.config, self.spec, self.data, self.mj_model
        k = self.step_count
        stride = self.desired.stride_time[s["desired_index"]]
        phase_now = k * self.control_dt / stride
        tgt_b, tgt_h, vtgt_b, vtgt_h = self._user_targets(phase_now)
        rand = self.rand
        kp_u, kd_u, lim = s["kp"], s["kd"], s["user_torque_limit"]
        step_key = None
        if rand is not None:
            if self._key is not None:
                self._key, step_key = jax.random.split(self._key)
            kp_u, kd_u = kp_u * float(rand.user_gain_scale), kd_u * float(rand.user_gain_scale)
            lim = lim * float(rand.user_torque_scale)
            action = np.asarray(action, np.float64)
            line = self._action_line
            self._action_line = R.push(line, action, np)
            k_act = int(rand.action_delay)
            action = line[k_act - 1] if k_act > 0 else action
        self._perturbation()
        qpos0, qvel0, act0 = d.qpos.copy(), d.qvel.copy(), d.act.copy()
        force0 = d.actuator_force.copy()
        v_before = self._tracked(d.qvel, velocity=True)
        d.ctrl[:] = 0.0
        torque_scale = 1.0 if rand is None else rand.torque_scale
        if c.drive == "torque":
            exo = np.clip(np.asarray(action, np.float64), -1.0, 1.0) * (c.torque_limit / c.model.exo_gear)
            d.ctrl[self._exo_act] = exo * torque_scale
        else:
            offset, tau_ff = driver.split_action(np.asarray(action, np.float64), c, np)
        with np.errstate(all="ignore"):
            for i in range(self.n_substeps):
                if i % self._user_every == 0:  # the user's torque, held for update_dt
                    q_a, v_a = d.qpos[self._q_aff], d.qvel[self._v_aff]
                    q_o, v_o = d.qpos[self._q_oth], d.qvel[self._v_oth]
                    u_a = np.clip(kp_u * (tgt_b - q_a) + kd_u * (vtgt_b - v_a), -lim, lim)
                    u_a = u_a + self._pert_torque + self._spasticity(v_a)
                    u_o = np.clip(kp_u * (tgt_h - q_o) + kd_u * (vtgt_h - v_o), -lim, lim)
                d.ctrl[self._user_aff] = u_a
                d.ctrl[self._user_oth] = u_o
                if c.drive == "impedance":
                    q_goal, v_goal = self._tracked_goal((k * self.n_substeps + i + 1) * self.physics_dt / stride)
                    q, v = self._tracked(d.qpos, velocity=False), self._tracked(d.qvel, velocity=True)
                    tau = driver.command(q, v, q_goal + offset, v_goal, tau_ff, self._drv_kp, self._drv_kd, c, np)
                    d.ctrl[self._exo_act] = tau / c.model.exo_gear * torque_scale
                mujoco.mj_step(m, d)
        finite = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
        k1 = k + 1
        self.step_count = k1
        phase = k1 * self.control_dt / stride
        length = self.episode_length()
        if finite:
            self._qacc = (self._tracked(d.qvel, velocity=True) - v_before) / self.control_dt
        else:  # keep the last good state, as the MJX env does
            d.qpos[:], d.qvel[:], d.act[:] = qpos0, qvel0, act0
            d.actuator_force[:] = force0
            self._qacc = np.zeros(3 * len(self._sides))
            self.failed = True
        q = self._tracked(d.qpos, velocity=False)
        goal = self._tracked_goal(phase)[0]
        pmin, pmax = self._extremes()
        reward, r_track, r_band = tracking_reward_np(
            q, goal, pmin, pmax, w_tracking=c.w_tracking, w_band=c.w_band,
            joint_weights=tuple(c.joint_weights) * len(self._sides), band=np.deg2rad(c.band_deg))
        if not finite:
            reward = -c.w_tracking * c.failure_error_rad * sum(c.joint_weights) * len(self._sides) * (length - k)
        done = (not finite) or k1 >= length
        obs = self._observe(phase)
        if rand is not None:  # what the controller sees, as in MJX
            fresh = R.noisy(obs, self._sensor_noise(step_key), rand, self._noise_mq, self._noise_mv)
            self._obs_line = R.push(self._obs_line, fresh, np)
            obs = self._obs_line[int(rand.obs_delay)].copy()
        err = np.rad2deg(np.abs(goal - q))
        exo_applied = d.actuator_force[self._exo_act] * c.model.exo_gear
        user_applied = d.actuator_force[self._user_aff]
        grf = float(foot_vertical_force_native(self.model, d)[self._foot_aff])
        names = self.tracked_names
        metrics = {f"abs_err_{n}_deg": float(err[i]) for i, n in enumerate(names)}
        metrics.update({f"exo_torque_{n}": float(exo_applied[i]) for i, n in enumerate(names)})
        metrics.update({f"user_torque_{j}": float(user_applied[i]) for i, j in enumerate(JOINTS)})
        metrics.update(reward_tracking=float(r_track), reward_band=float(r_band), grf_z=grf,
                       foot_contact=float(grf > c.contact_threshold))
        if not finite:
            metrics = {n: 0.0 for n in metrics}
        metrics["failure"] = 0.0 if finite else 1.0
        return obs, float(reward), bool(done), metrics

    def tracked_truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True angles (rad), velocities (rad/s) and goals (rad) of the tracked joints now (the
        observation may be delayed and noisy under `env.randomize`)."""
        stride = self.desired.stride_time[self.spec["desired_index"]]
        goal = self._tracked_goal(self.step_count * self.control_dt / stride)[0]
        return self._tracked(self.data.qpos, velocity=False), self._tracked(self.data.qvel, velocity=True), goal

    # ------------------------------------------------------------------ pieces
    def _goals(self, phase: float):
        s = self.spec
        q_d, v_d = self.desired.lookup(s["desired_index"], phase)
        q_h, v_h = self.desired.lookup(s["desired_index"], phase + 0.5)
        sc = s["desired_scale"]
        sh = sc if self.config.user.healthy_leg_scaled else 1.0
        return sc * q_d, sh * q_h, sc * v_d, sh * v_h

    def _user_targets(self, phase: float):
        s = self.spec
        q_b, v_b = self.baseline.lookup(s["baseline_index"], phase)
        ratio = self.baseline.stride_time[s["baseline_index"]] / self.desired.stride_time[s["desired_index"]]
        _, q_h, _, v_h = self._goals(phase)
        return s["baseline_scale"] * q_b, q_h, s["baseline_scale"] * v_b * ratio, v_h

    def _tracked(self, x: np.ndarray, *, velocity: bool) -> np.ndarray:
        a = x[self._v_aff if velocity else self._q_aff]
        if len(self._sides) == 1:
            return a.copy()
        return np.concatenate([a, x[self._v_oth if velocity else self._q_oth]])

    def _tracked_goal(self, phase: float):
        s = self.spec
        q_d, v_d = self.desired.lookup(s["desired_index"], phase)
        q_d, v_d = s["desired_scale"] * q_d, s["desired_scale"] * v_d
        if len(self._sides) == 1:
            return q_d, v_d
        q_o, v_o = self.desired.lookup(s["desired_index"], phase + 0.5)
        return np.concatenate([q_d, s["desired_scale"] * q_o]), np.concatenate([v_d, s["desired_scale"] * v_o])

    def _extremes(self):
        i, sc = self.spec["desired_index"], self.spec["desired_scale"]
        n = len(self._sides)
        return np.tile(self.desired.q_min[i] * sc, n), np.tile(self.desired.q_max[i] * sc, n)

    def _observe(self, phase: float) -> np.ndarray:
        c, d = self.config, self.data
        q = self._tracked(d.qpos, velocity=False)
        v = self._tracked(d.qvel, velocity=True)
        goal = self._tracked_goal(phase)[0]
        torque = d.actuator_force[self._exo_act] * c.model.exo_gear / c.torque_limit
        per_joint = np.stack([torque, v, q, v, self._qacc, goal - q, goal], axis=-1)
        parts = [per_joint.reshape(-1)]
        if c.obs.phase:
            ang = 2.0 * np.pi * phase
            parts.append(np.array([np.sin(ang), np.cos(ang)]))
        stride = self.desired.stride_time[self.spec["desired_index"]]
        for ahead in c.obs.preview_steps:
            parts.append(self._tracked_goal(phase + ahead * self.control_dt / stride)[0])
        return finish_observation(parts, c, d.qpos[self._q_oth], d.qvel[self._v_oth],
                                  lambda: foot_vertical_force_native(self.model, d) / self.model.body_weight, np)

    def _perturbation(self) -> None:
        u = self.config.user
        peak = u.perturbation_torque if self.rand is None else float(self.rand.perturbation_torque)
        if peak == 0.0:
            return
        start = self._pert_rng.uniform(size=3) < u.perturbation_rate * self.control_dt
        size = self._pert_rng.uniform(-1.0, 1.0, size=3) * peak
        n = max(1, int(round(u.perturbation_duration / self.control_dt)))
        new = start & (self._pert_left <= 0)
        self._pert_left = np.where(new, n, np.maximum(self._pert_left - 1, 0))
        self._pert_torque = np.where(new, size, np.where(self._pert_left > 0, self._pert_torque, 0.0))

    def _spasticity(self, v: np.ndarray) -> np.ndarray:
        u = self.config.user
        gain = u.spasticity_gain if self.rand is None else float(self.rand.spasticity_gain)
        if gain == 0.0:
            return np.zeros_like(v)
        return -gain * np.sign(v) * np.maximum(np.abs(v) - u.spasticity_threshold, 0.0)


def reset_noise(key: Any, config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """The reset noise (rad (6,), rad/s (6,)) the MJX env draws from `key` in `reset_to`."""
    k_q, k_v, _ = jax.random.split(key, 3)
    nq = np.deg2rad(config.reset_noise_deg) * np.asarray(jax.random.uniform(k_q, (6,), minval=-1.0, maxval=1.0))
    nv = config.reset_vel_noise * np.asarray(jax.random.uniform(k_v, (6,), minval=-1.0, maxval=1.0))
    return nq.astype(np.float64), nv.astype(np.float64)
