"""The batched exoskeleton gait environment (brax `Env` interface, pure, jit/vmap-able).

One episode is one gait cycle of a desired pattern: `round(stride_time / control_dt)`
control steps. Every episode draws its own desired pattern and scale, a post-stroke
baseline pattern and scale, and the user's strength (PD gains, torque limit). The user's
affected leg is driven toward the scaled baseline by the user's own torque actuators; the
exoskeleton policy must override it (and the passive muscles) to track the desired pattern.

Time: the gait phase at control step k is k * control_dt / stride_time; desired and
baseline are read at the same phase (the user walks at the desired cadence), the healthy leg
half a cycle later. The end of the cycle is a truncation (`info["truncation"] = 1`, bootstrap);
a non-finite physics state is a termination, counted in `metrics["failure"]`, and its
observation / reward are replaced by finite values so no NaN leaves the env.

Training episodes may carry a desired-pattern augmentation (`EnvConfig.augment`: a blend of
two set patterns plus a per-joint offset); evaluation specs never do, and with it off the
spec's augmentation fields are None, so the program is the same as without the feature.
The same holds for the observed phase's per-episode error (`EnvConfig.obs.phase_noise`) and
for domain randomisation (`EnvConfig.randomize`, `exojax.sim.randomize`): with it on, the spec
carries the episode's draws (`EpisodeSpec.rand`), each step runs on an `mjx.Model` whose
randomised fields are that episode's values, and `info` holds the delay lines of the
observation and the action; `State.obs` is then what the controller sees (delayed, noisy),
while reward and metrics are the true state's.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct
from mujoco import mjx

from exojax import gait
from exojax.config import ConfigError
from exojax.gait.table import lookup_acceleration
from exojax.sim import driver
from exojax.sim import randomize as R
from exojax.sim.env_config import EnvConfig
from exojax.sim.model import ExoModel, build_model, foot_vertical_force
from exojax.sim.observation import JOINTS, ObservedEnv, finish_observation, observation_layout
from exojax.sim.reward import RewardWeights, tracking_reward

CT_PROBE_NM = 10.0  # torque probe of the physics-rate computed torque, N m per tracked dof


@struct.dataclass
class EpisodeSpec:
    """What one episode is: which patterns, which scales, which user.

    Fields are scalars per env (arrays of them under vmap). `reset_to` accepts any spec,
    so evaluation protocols and users' own patterns run through the same env.
    """

    desired_index: jax.Array
    desired_scale: jax.Array
    baseline_index: jax.Array
    baseline_scale: jax.Array
    kp: jax.Array
    kd: jax.Array
    user_torque_limit: jax.Array
    # Desired-pattern augmentation (training only, `EnvConfig.augment`); None = the set's
    # pattern as it is. Blend: (1 - w) * pattern + w * pattern[blend_index]; offset (3,) rad.
    blend_index: jax.Array | None = None
    blend_weight: jax.Array | None = None
    offset: jax.Array | None = None
    # Error of the observed phase (cycles, training only: `EnvConfig.obs.phase_noise`); None = exact.
    phase_offset: jax.Array | None = None
    # Domain randomisation draws (`EnvConfig.randomize`); None = the nominal env (randomisation
    # off). With it on, `reset_to` fills a None with the nominal draws.
    rand: R.Randomization | None = None


class _Plant(NamedTuple):
    """What one control step runs on: the episode's model and user, the pulse, the (delayed) action."""

    model: mjx.Model
    kp: jax.Array
    kd: jax.Array
    limit: jax.Array
    pert_torque: jax.Array
    pert_left: jax.Array
    action: jax.Array
    action_line: jax.Array | None  # the delay line's new contents (randomisation only)


class ExoGaitEnv(ObservedEnv, Env):
    """Exoskeleton gait tracking: a post-stroke user, an H2-like exo, one gait cycle per episode."""

    def __init__(
        self,
        config: EnvConfig = EnvConfig(),
        *,
        model: ExoModel | None = None,
        desired: gait.PatternSet | None = None,
        baseline: gait.PatternSet | None = None,
    ):
        self.config = config
        self.model = model if model is not None else build_model(config.model)
        self._load_patterns(desired, baseline)
        self._build_physics()
        self._index_joints()
        self._check_limits()
        self._weights = RewardWeights(
            w_tracking=config.w_tracking,
            w_band=config.w_band,
            joint_weights=tuple(config.joint_weights) * len(self._sides),
            band=float(np.deg2rad(config.band_deg)),
        )
        self._layout = observation_layout(config)
        self._randomized = config.randomize.enabled
        if self._randomized:
            self._setup_randomization()
        self._setup_drive()
        self._setup_contacts()

    # ----------------------------------------------------------------- construction
    def _load_patterns(self, desired: gait.PatternSet | None, baseline: gait.PatternSet | None) -> None:
        """The desired and baseline sets and their spline tables; extras appended for training."""
        config = self.config
        self.n_extra_desired = 0  # extras are the last n patterns of desired_set (training only)
        if desired is None:  # the training distribution: desired_set, plus extras if configured
            desired = gait.load_set(config.desired_set)
            if config.extra_desired_set:
                extra = gait.load_set(config.extra_desired_set)
                clash = sorted(set(desired.names) & set(extra.names))
                if clash:
                    raise ConfigError(f"env.extra_desired_set {config.extra_desired_set!r} repeats pattern names of "
                                      f"env.desired_set {config.desired_set!r}: {clash[:5]}")
                self.n_extra_desired = len(extra)
                desired = gait.PatternSet(desired.patterns + extra.patterns, desired.folder, desired.set)
        # else: an explicit set (evaluation): exactly these patterns, drawn uniformly
        self.desired_set = desired
        self.baseline_set = baseline if baseline is not None else gait.load_set(config.baseline_set)
        if len(self.desired_set) == 0 or len(self.baseline_set) == 0:
            raise ConfigError(f"empty pattern set: desired {config.desired_set!r} or baseline {config.baseline_set!r}")
        self.desired = gait.GaitTable.from_set(self.desired_set)
        self.baseline = gait.GaitTable.from_set(self.baseline_set)

    def _build_physics(self) -> None:
        """The stepped MjModel / mjx.Model, the time steps and the episode lengths."""
        config, m = self.config, self.model
        self._exo_act = jnp.asarray(np.concatenate([m.exo_actuator[s] for s in config.actuated_sides]))
        # The MjModel this env steps (the implicit impedance driver adds its damping to the exo motors).
        self.mj_model = driver.driven_model(m.mj_model, np.asarray(self._exo_act), config)
        # On this process's device (mjx's default, jax.devices()[0], belongs to process 0 under jax.distributed).
        local = jax.local_devices()[0]
        self.mjx_model = mjx.put_model(self.mj_model, device=local)
        self._data0 = mjx.make_data(self.mj_model, device=local)
        self.control_dt = float(m.cfg.control_dt)
        self.physics_dt = float(m.cfg.physics_dt)
        self.n_substeps = int(m.n_substeps)
        self._user_every = config.user_substeps
        # Control steps per episode, per desired pattern.
        self.episode_lengths = np.rint(np.asarray(self.desired_set.stride_time_s) / self.control_dt).astype(np.int32)
        if (self.episode_lengths < 2).any():
            raise ConfigError(f"stride times {self.desired_set.stride_time_s} are too short for control_dt "
                              f"{self.control_dt}")

    def _index_joints(self) -> None:
        """qpos / qvel / actuator indices of the affected and the other leg."""
        config, m = self.config, self.model
        aff, oth = config.affected_side, config.other_side
        self._sides = config.actuated_sides
        self._q_aff = jnp.asarray(m.qpos_joint[aff])
        self._v_aff = jnp.asarray(m.qvel_joint[aff])
        self._q_oth = jnp.asarray(m.qpos_joint[oth])
        self._v_oth = jnp.asarray(m.qvel_joint[oth])
        self._user_aff = jnp.asarray(m.user_actuator[aff])
        self._user_oth = jnp.asarray(m.user_actuator[oth])
        self._v_tracked = jnp.asarray(np.concatenate([m.qvel_joint[s] for s in self._sides]))
        self._foot_aff = 0 if aff == "r" else 1

    def _check_limits(self) -> None:
        """Refuse torque limits the model's actuators would clip silently."""
        config = self.config
        # joint torque = gear x actuator force; ctrlrange caps the force at model limit / gear
        self._exo_gear = float(config.model.exo_gear)
        if config.torque_limit > config.model.exo_torque_limit:
            raise ConfigError(
                f"env.torque_limit = {config.torque_limit} N m exceeds the model's exo actuator limit "
                f"model.exo_torque_limit = {config.model.exo_torque_limit} N m (it would be clipped silently)")
        user_cap = min(config.model.user_torque_limit)
        if config.user.torque_limit_range[1] > user_cap:
            raise ConfigError(
                f"user.torque_limit_range = {config.user.torque_limit_range}: the upper end exceeds the model's "
                f"user actuator limit model.user_torque_limit = {config.model.user_torque_limit} N m "
                f"(raise that too, or the user's torque is clipped silently)")

    def _setup_randomization(self) -> None:
        """Sizes and indices of the randomised fields, sensor-noise maps, delay-line lengths."""
        config = self.config
        self._rand_sizes = R.sizes(self.mj_model, config)
        self._rand_index = R.field_index(self.model, config)
        self._noise_mq, self._noise_mv = (jnp.asarray(x) for x in R.noise_matrices(self._layout, config))
        self._obs_line = config.delay_steps("obs_latency_range")[1] + 1  # newest + the oldest that can be read
        self._act_line = max(config.delay_steps("control_delay_range")[1], 1)

    def _setup_drive(self) -> None:
        """Gains of the impedance driver's PD and of its computed-torque law, per tracked joint."""
        config = self.config
        kp, kd = driver.joint_gains(config)
        self._drv_kp, self._drv_kd = jnp.asarray(kp, jnp.float32), jnp.asarray(kd, jnp.float32)
        wn = np.tile(config.driver.ct_wn, len(self._sides))
        self._ct_kp = jnp.asarray(wn**2, jnp.float32)
        self._ct_kd = jnp.asarray(2.0 * np.tile(config.driver.ct_zeta, len(self._sides)) * wn, jnp.float32)

    def _setup_contacts(self) -> None:
        """The harness's vertical pelvis dof and the foot spheres that stand the model on the floor at reset."""
        m = self.model
        self._harness = self.config.model.pelvis == "harness"
        if self._harness:
            self._pelvis_z = int(m.pelvis_qpos[1])
            geoms = np.concatenate([m.foot_geoms["r"], m.foot_geoms["l"]])
            self._foot_geoms = jnp.asarray(geoms)
            self._foot_radius = jnp.asarray(m.mj_model.geom_size[geoms, 0])

    # ----------------------------------------------------------------- interface
    @property
    def backend(self) -> str:
        """Physics backend name (brax interface)."""
        return "mjx"

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return self.control_dt

    def max_episode_length(self) -> int:
        """The longest episode (control steps) over the desired set."""
        return int(self.episode_lengths.max())

    # ----------------------------------------------------------------- episodes
    def sample_spec(self, rng: jax.Array) -> EpisodeSpec:
        """Draw an episode: desired pattern and scale, baseline and scale, user strength."""
        c = self.config
        k = jax.random.split(rng, 7)

        def u(key: jax.Array, lohi: tuple[float, float]) -> jax.Array:
            return jax.random.uniform(key, (), minval=lohi[0], maxval=lohi[1])

        n_main = len(self.desired_set) - self.n_extra_desired
        desired_index = jax.random.randint(k[0], (), 0, n_main)
        if self.n_extra_desired:  # own key stream: without extras the draws stay as they were
            ke = jax.random.split(jax.random.fold_in(rng, 0xE7A), 2)
            extra_index = n_main + jax.random.randint(ke[1], (), 0, self.n_extra_desired)
            use_extra = jax.random.uniform(ke[0], ()) < c.extra_desired_probability
            desired_index = jnp.where(use_extra, extra_index, desired_index)
        spec = EpisodeSpec(
            desired_index=desired_index,
            desired_scale=u(k[1], c.scale_range),
            baseline_index=jax.random.randint(k[2], (), 0, len(self.baseline_set)),
            baseline_scale=u(k[3], c.baseline_scale_range),
            kp=u(k[4], c.user.kp_range),
            kd=u(k[5], c.user.kd_range),
            user_torque_limit=u(k[6], c.user.torque_limit_range),
        )
        if c.obs.phase_noise > 0.0:  # own key stream: the draws above stay as they were
            kp = jax.random.fold_in(rng, 0xF45E)
            spec = spec.replace(phase_offset=c.obs.phase_noise * jax.random.uniform(kp, (), minval=-1.0, maxval=1.0))
        if self._randomized:  # own key stream (randomize.DRAW_FOLD) as well
            spec = spec.replace(rand=R.draw(R.uniforms(rng, *self._rand_sizes), c, *self._rand_sizes, jnp))
        a = c.augment
        if not a.enabled:
            return spec
        # Own key stream (fold_in), so switching augmentation on leaves the draws above as they were.
        ka = jax.random.split(jax.random.fold_in(rng, 0xA11), 4)
        on = jax.random.uniform(ka[0], ()) < a.probability
        w = jax.random.uniform(ka[1], ()) if a.blend else jnp.zeros(())
        offset = jnp.deg2rad(a.offset_deg) * jax.random.uniform(ka[3], (3,), minval=-1.0, maxval=1.0)
        return spec.replace(
            blend_index=jax.random.randint(ka[2], (), 0, len(self.desired_set)),
            blend_weight=jnp.where(on, w, 0.0),
            offset=jnp.where(on, offset, 0.0),
        )

    def reset(self, rng: jax.Array) -> State:
        """Start an episode drawn from the training distribution."""
        k_spec, k_init = jax.random.split(rng)
        return self.reset_to(self.sample_spec(k_spec), k_init)

    def reset_to(self, spec: EpisodeSpec, rng: jax.Array) -> State:
        """Start the episode `spec` near the desired pattern's first frame (small noise)."""
        c = self.config
        if spec.rand is not None and not self._randomized:
            raise ValueError("the episode spec carries randomisation draws but env.randomize is off")
        if self._randomized and spec.rand is None:
            spec = spec.replace(rand=R.nominal(c, *self._rand_sizes, jnp))
        k_q, k_v, k_next = jax.random.split(rng, 3)
        stride = self._stride_time(spec)
        length = self._episode_length(spec)
        goal_aff, goal_oth, vel_aff, vel_oth = self._goals(spec, jnp.zeros(()))
        if len(self._sides) == 2:  # the other leg is tracked too: start it on its own goal
            goal, vel = self._tracked_goal(spec, jnp.zeros(()))
            goal_oth, vel_oth = goal[3:], vel[3:]
        noise_q = jnp.deg2rad(c.reset_noise_deg) * jax.random.uniform(k_q, (6,), minval=-1.0, maxval=1.0)
        noise_v = c.reset_vel_noise * jax.random.uniform(k_v, (6,), minval=-1.0, maxval=1.0)
        d = self._data0
        qpos = d.qpos.at[self._q_aff].set(goal_aff + noise_q[:3]).at[self._q_oth].set(goal_oth + noise_q[3:])
        qvel = d.qvel.at[self._v_aff].set(vel_aff + noise_v[:3]).at[self._v_oth].set(vel_oth + noise_v[3:])
        d = d.replace(qpos=qpos, qvel=qvel)
        if self._harness:
            d = self._stand_on_floor(d)
        info = {
            "rng": k_next,
            "spec": spec,
            "step": jnp.zeros((), jnp.int32),
            "episode_length": length,
            "stride_time": stride,
            "truncation": jnp.zeros(()),
            "qacc": jnp.zeros((3 * len(self._sides),)),
            "perturb_torque": jnp.zeros((3,)),
            "perturb_left": jnp.zeros((3,), jnp.int32),
        }
        obs = self._observe(d, spec, info, jnp.zeros(()))
        if self._randomized:  # the delay lines start full of the first reading and of no command
            first = R.noisy(obs, R.sensor_noise(k_next), spec.rand, self._noise_mq, self._noise_mv)
            info["obs_line"] = jnp.tile(first[None], (self._obs_line, 1))
            info["action_line"] = jnp.zeros((self._act_line, self.action_size))
            obs = info["obs_line"][spec.rand.obs_delay]
        zero = jnp.zeros(())
        metrics = self._zero_metrics()
        return State(pipeline_state=d, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

    def _stand_on_floor(self, d: mjx.Data) -> mjx.Data:
        """Move the pelvis vertically so the lowest foot sphere just touches the floor."""
        kin = mjx.kinematics(self.mjx_model, d)
        bottom = jnp.min(kin.geom_xpos[self._foot_geoms, 2] - self._foot_radius)
        return d.replace(qpos=d.qpos.at[self._pelvis_z].add(-bottom))

    # ----------------------------------------------------------------- dynamics
    def step(self, state: State, action: jax.Array) -> State:
        """One control step of `n_substeps` physics steps: the exo torque held (torque drive) or the
        driver's law evaluated at every physics step (impedance drive); the user's PD inside."""
        info = state.info
        spec: EpisodeSpec = info["spec"]
        d0 = state.pipeline_state
        k = info["step"]
        phase_now = k * self.control_dt / info["stride_time"]
        # The user's targets for this control step (their intent, read at the current phase).
        targets = self._user_targets(spec, phase_now)
        rng, k_pert = jax.random.split(info["rng"])
        plant = self._episode_plant(spec, info, k_pert, action)
        ctrl0, cmd = self._exo_command(d0, plant.action, spec.rand)
        d = self._simulate(plant, d0, ctrl0, cmd, spec, k, info["stride_time"], targets)

        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        k1 = k + 1
        phase = k1 * self.control_dt / info["stride_time"]
        v_tracked_before = self._tracked(d0.qvel, velocity=True)
        qacc = (self._tracked(d.qvel, velocity=True) - v_tracked_before) / self.control_dt
        new_info = dict(info, rng=rng, step=k1, qacc=jnp.where(finite, qacc, 0.0),
                        perturb_torque=plant.pert_torque, perturb_left=plant.pert_left)
        # After a blow-up, keep the last good physics state so nothing downstream sees NaN.
        d = jax.tree_util.tree_map(lambda new, old: jnp.where(finite, new, old), d, d0)

        q, goal, reward, parts = self._reward(d, spec, phase, finite, info["episode_length"] - k)
        truncation = (finite & (k1 >= info["episode_length"])).astype(reward.dtype)
        done = jnp.where(finite, truncation, jnp.ones_like(truncation))
        new_info["truncation"] = truncation
        obs = self._observe(d, spec, new_info, phase)
        if spec.rand is not None:  # what the controller sees: noisy, from obs_delay steps ago
            rand = spec.rand
            fresh = R.noisy(obs, R.sensor_noise(k_pert), rand, self._noise_mq, self._noise_mv)
            new_info["obs_line"] = R.push(info["obs_line"], fresh, jnp)
            new_info["action_line"] = plant.action_line
            obs = new_info["obs_line"][rand.obs_delay]
        metrics = self._step_metrics(d, q, goal, parts, finite, reward.dtype)
        return state.replace(pipeline_state=d, obs=obs, reward=reward, done=done, metrics=metrics, info=new_info)

    # ----------------------------------------------------------------- step pieces
    def _episode_plant(self, spec: EpisodeSpec, info: dict, k_pert: jax.Array, action: jax.Array) -> _Plant:
        """This episode's model, user and pulses; under randomisation its delayed action too."""
        rand = spec.rand
        kp_u, kd_u, lim_u = spec.kp, spec.kd, spec.user_torque_limit
        if rand is None:
            pert_torque, pert_left = self._perturbation(k_pert, info["perturb_torque"], info["perturb_left"])
            return _Plant(self.mjx_model, kp_u, kd_u, lim_u, pert_torque, pert_left, action, None)
        mjm = R.apply_mjx(self.mjx_model, rand, self._rand_index)
        kp_u, kd_u = kp_u * rand.user_gain_scale, kd_u * rand.user_gain_scale
        lim_u = lim_u * rand.user_torque_scale
        pert_torque, pert_left = self._perturbation(k_pert, info["perturb_torque"], info["perturb_left"],
                                                    rand.perturbation_torque)
        line = info["action_line"]  # the commands of the last steps, newest first
        action_line = R.push(line, action, jnp)
        action = jnp.where(rand.action_delay > 0, line[jnp.maximum(rand.action_delay - 1, 0)], action)
        return _Plant(mjm, kp_u, kd_u, lim_u, pert_torque, pert_left, action, action_line)

    def _exo_command(self, d0: mjx.Data, action: jax.Array, rand: R.Randomization | None):
        """(ctrl before the substeps, driver command): the held exo torque, or the driver's offset / feedforward."""
        c = self.config
        if c.drive == "torque":  # the action is the exo torque, held for the control step
            exo = jnp.clip(action, -1.0, 1.0) * (c.torque_limit / self._exo_gear)  # actuator ctrl
            if rand is not None:
                exo = exo * rand.torque_scale
            return d0.ctrl.at[self._exo_act].set(exo), None
        return d0.ctrl, driver.split_action(action, c, jnp)

    def _user_torque(self, d: mjx.Data, plant: _Plant, targets: tuple, rand: R.Randomization | None):
        """The user's torque on the affected and the other leg: PD toward their targets, plus pulse and spasticity."""
        tgt_b, tgt_h, vtgt_b, vtgt_h = targets
        q_a, v_a = d.qpos[self._q_aff], d.qvel[self._v_aff]
        q_o, v_o = d.qpos[self._q_oth], d.qvel[self._v_oth]
        kp_u, kd_u, lim = plant.kp, plant.kd, plant.limit
        u_a = jnp.clip(kp_u * (tgt_b - q_a) + kd_u * (vtgt_b - v_a), -lim, lim)
        u_a = u_a + plant.pert_torque + self._spasticity(v_a, None if rand is None else rand.spasticity_gain)
        u_o = jnp.clip(kp_u * (tgt_h - q_o) + kd_u * (vtgt_h - v_o), -lim, lim)
        return u_a, u_o

    def _simulate(self, plant: _Plant, d0: mjx.Data, ctrl0: jax.Array, cmd, spec: EpisodeSpec, k: jax.Array,
                  stride: jax.Array, targets: tuple) -> mjx.Data:
        """The control step's physics steps, the user's torque (and the impedance driver's) inside."""
        c, rand = self.config, spec.rand
        first = k * self.n_substeps  # physics steps before this control step

        def substep(i, carry):
            d, u_a, u_o = carry
            if self._user_every == 1:
                u_a, u_o = self._user_torque(d, plant, targets, rand)
            else:  # the user's torque is recomputed every update_dt and held in between
                new_a, new_o = self._user_torque(d, plant, targets, rand)
                fresh = i % self._user_every == 0
                u_a, u_o = jnp.where(fresh, new_a, u_a), jnp.where(fresh, new_o, u_o)
            ctrl = ctrl0.at[self._user_aff].set(u_a).at[self._user_oth].set(u_o)
            if c.drive == "impedance":
                phase_i = (first + i + 1) * self.physics_dt / stride  # the end of this physics step
                exo_i = self._driver_ctrl(d, ctrl, spec, phase_i, cmd)
                ctrl = ctrl.at[self._exo_act].set(exo_i if rand is None else exo_i * rand.torque_scale)
            return mjx.step(plant.model, d.replace(ctrl=ctrl)), u_a, u_o

        zeros3 = jnp.zeros((3,))
        d, _, _ = jax.lax.fori_loop(0, self.n_substeps, substep, (d0, zeros3, zeros3))
        return d

    def _reward(self, d: mjx.Data, spec: EpisodeSpec, phase: jax.Array, finite: jax.Array, remaining: jax.Array):
        """(tracked angles, goals, reward, reward parts); a blow-up costs the failure error for the remaining steps."""
        c = self.config
        q = self._tracked(d.qpos, velocity=False)
        goal, _ = self._tracked_goal(spec, phase)
        pmin, pmax = self._tracked_extremes(spec)
        reward, parts = tracking_reward(q, goal, pmin, pmax, self._weights)
        remaining = remaining.astype(reward.dtype)
        fail_reward = -c.w_tracking * c.failure_error_rad * sum(self._weights.joint_weights) * remaining
        reward = jnp.where(finite, reward, fail_reward)
        parts = {n: jnp.where(finite, v, 0.0) for n, v in parts.items()}
        return q, goal, reward, parts

    def _step_metrics(self, d: mjx.Data, q: jax.Array, goal: jax.Array, parts: dict, finite: jax.Array,
                      dtype) -> dict[str, jax.Array]:
        """Per-step metrics: tracking error (deg), exo and user torques, reward parts, contact, failure."""
        c = self.config
        err_deg = jnp.rad2deg(jnp.abs(goal - q))
        exo_applied = d.actuator_force[self._exo_act] * self._exo_gear
        user_applied = d.actuator_force[self._user_aff]
        grf = foot_vertical_force(self.model, d)[self._foot_aff]
        metrics = {f"abs_err_{n}_deg": err_deg[i] for i, n in enumerate(self.tracked_names)}
        metrics.update({f"exo_torque_{n}": exo_applied[i] for i, n in enumerate(self.tracked_names)})
        metrics.update({f"user_torque_{j}": user_applied[i] for i, j in enumerate(JOINTS)})
        metrics.update(parts)
        metrics["grf_z"] = grf
        metrics["foot_contact"] = (grf > c.contact_threshold).astype(dtype)
        metrics["failure"] = 1.0 - finite.astype(dtype)
        return {n: jnp.where(finite, v, 0.0) if n != "failure" else v for n, v in metrics.items()}

    # ----------------------------------------------------------------- pieces
    def _zero_metrics(self) -> dict[str, jax.Array]:
        z = jnp.zeros(())
        names = [f"abs_err_{n}_deg" for n in self.tracked_names]
        names += [f"exo_torque_{n}" for n in self.tracked_names]
        names += [f"user_torque_{j}" for j in JOINTS]
        names += ["reward_tracking", "reward_band", "grf_z", "foot_contact", "failure"]
        return {n: z for n in names}

    def _stride_time(self, spec: EpisodeSpec) -> jax.Array:
        """Stride time (s) of this episode's desired pattern (blended when augmented)."""
        t = self.desired.stride_time[spec.desired_index]
        if spec.blend_weight is None:
            return t
        w = spec.blend_weight
        return (1.0 - w) * t + w * self.desired.stride_time[spec.blend_index]

    def _episode_length(self, spec: EpisodeSpec) -> jax.Array:
        """Control steps of this episode: round(stride time / control_dt)."""
        length = jnp.asarray(self.episode_lengths)[spec.desired_index]
        if spec.blend_weight is None:
            return length
        blended = jnp.round(self._stride_time(spec) / self.control_dt).astype(length.dtype)
        return jnp.where(spec.blend_weight == 0.0, length, blended)

    def _pattern(self, spec: EpisodeSpec, phase: jax.Array):
        """This episode's desired angles (rad) and velocities (rad/s) at `phase`, unscaled."""
        q, v = gait.lookup(self.desired, spec.desired_index, phase)
        if spec.blend_weight is None:
            return q, v
        q_b, v_b = gait.lookup(self.desired, spec.blend_index, phase)
        w = spec.blend_weight
        t_a = self.desired.stride_time[spec.desired_index]
        t_b = self.desired.stride_time[spec.blend_index]
        # lookup's velocities are per each pattern's own stride time; the blend runs on its own.
        v = ((1.0 - w) * v * t_a + w * v_b * t_b) / self._stride_time(spec)
        return (1.0 - w) * q + w * q_b + spec.offset, v

    def _goals(self, spec: EpisodeSpec, phase: jax.Array):
        """Desired angle / velocity of the affected leg and healthy-leg target at `phase`."""
        q_d, v_d = self._pattern(spec, phase)
        q_h, v_h = self._pattern(spec, phase + 0.5)
        s = spec.desired_scale
        sh = s if self.config.user.healthy_leg_scaled else 1.0
        return gait.scale(q_d, s), gait.scale(q_h, sh), gait.scale(v_d, s), gait.scale(v_h, sh)

    def _user_targets(self, spec: EpisodeSpec, phase: jax.Array):
        """The user's own targets: scaled baseline (affected leg), healthy pattern (other leg)."""
        q_b, v_b = gait.lookup(self.baseline, spec.baseline_index, phase)
        # The baseline is replayed at the desired pattern's cadence, so its velocity is
        # rescaled from the baseline's own stride time to the desired one.
        ratio = self.baseline.stride_time[spec.baseline_index] / self._stride_time(spec)
        _, q_h, _, v_h = self._goals(spec, phase)
        return gait.scale(q_b, spec.baseline_scale), q_h, gait.scale(v_b, spec.baseline_scale) * ratio, v_h

    def _tracked(self, x: jax.Array, *, velocity: bool) -> jax.Array:
        """Angles (or velocities) of the tracked joints, affected leg first."""
        a = x[self._v_aff if velocity else self._q_aff]
        if len(self._sides) == 1:
            return a
        return jnp.concatenate([a, x[self._v_oth if velocity else self._q_oth]])

    def _tracked_goal(self, spec: EpisodeSpec, phase: jax.Array):
        """Desired angles and velocities of the tracked joints at `phase`."""
        q_d, v_d = self._pattern(spec, phase)
        q_d, v_d = gait.scale(q_d, spec.desired_scale), gait.scale(v_d, spec.desired_scale)
        if len(self._sides) == 1:
            return q_d, v_d
        q_o, v_o = self._pattern(spec, phase + 0.5)
        q_o, v_o = gait.scale(q_o, spec.desired_scale), gait.scale(v_o, spec.desired_scale)
        return jnp.concatenate([q_d, q_o]), jnp.concatenate([v_d, v_o])

    def _tracked_extremes(self, spec: EpisodeSpec):
        """Min and max of the scaled desired pattern over its cycle, per tracked joint.

        For a blend, the blend of the two patterns' extremes: a bound (min of a sum >= sum of
        mins), so the band of G(q) is at most slightly wider than the exact one.
        """
        s = spec.desired_scale
        lo = self.desired.q_min[spec.desired_index]
        hi = self.desired.q_max[spec.desired_index]
        if spec.blend_weight is not None:
            w = spec.blend_weight
            lo = (1.0 - w) * lo + w * self.desired.q_min[spec.blend_index] + spec.offset
            hi = (1.0 - w) * hi + w * self.desired.q_max[spec.blend_index] + spec.offset
        lo, hi = lo * s, hi * s
        n = len(self._sides)
        return jnp.tile(lo, n), jnp.tile(hi, n)

    def _observe(self, d: mjx.Data, spec: EpisodeSpec, info: dict, phase: jax.Array) -> jax.Array:
        """The flat observation of `observation_layout`, finite by construction."""
        c = self.config
        q = self._tracked(d.qpos, velocity=False)
        v = self._tracked(d.qvel, velocity=True)
        goal, _ = self._tracked_goal(spec, phase)
        torque = d.actuator_force[self._exo_act] * self._exo_gear / c.torque_limit
        per_joint = jnp.stack([torque, v, q, v, info["qacc"], goal - q, goal], axis=-1)
        parts = [per_joint.reshape(-1)]
        if c.obs.phase:
            ang = 2.0 * jnp.pi * (phase if spec.phase_offset is None else phase + spec.phase_offset)
            parts.append(jnp.stack([jnp.sin(ang), jnp.cos(ang)]))
        for ahead in c.obs.preview_steps:
            p = phase + ahead * self.control_dt / info["stride_time"]
            parts.append(self._tracked_goal(spec, p)[0])
        return finish_observation(parts, c, d.qpos[self._q_oth], d.qvel[self._v_oth],
                                  lambda: foot_vertical_force(self.model, d) / self.model.body_weight, jnp)

    def _driver_ctrl(self, d: mjx.Data, ctrl: jax.Array, spec: EpisodeSpec, phase: jax.Array, cmd) -> jax.Array:
        """Exo actuator ctrl of the physics-rate driver at `phase` (the end of this physics step)."""
        c = self.config
        offset, tau_ff = cmd
        q_goal, v_goal = self._tracked_goal(spec, phase)
        q_goal = q_goal + offset
        q, v = self._tracked(d.qpos, velocity=False), self._tracked(d.qvel, velocity=True)
        if c.driver.feedback == "pd":
            tau = driver.command(q, v, q_goal, v_goal, tau_ff, self._drv_kp, self._drv_kd, c, jnp)
            return tau / self._exo_gear
        # Computed torque on the simulator's own model (as exojax.eval.controllers.computed_torque
        # at the control rate); the oracle's prediction includes the user's torque.
        qdd_goal = self._tracked_goal_acceleration(spec, phase)
        a_ref = qdd_goal + self._ct_kp * (q_goal - q) + self._ct_kd * (v_goal - v)
        known = ctrl.at[self._exo_act].set(0.0) if c.driver.feedback == "oracle" else jnp.zeros_like(ctrl)
        tau = driver.computed_torque(self.mjx_model, d.replace(ctrl=known), self._v_tracked, a_ref,
                                     CT_PROBE_NM) + tau_ff
        tau = jnp.where(jnp.isfinite(tau), tau, 0.0)
        if c.driver.damping == "explicit":
            tau = jnp.clip(tau, -c.torque_limit, c.torque_limit)
        return tau / self._exo_gear

    def _tracked_goal_acceleration(self, spec: EpisodeSpec, phase: jax.Array) -> jax.Array:
        """Desired accelerations (rad/s^2) of the tracked joints at `phase` (set patterns, no augmentation)."""
        acc = gait.scale(lookup_acceleration(self.desired, spec.desired_index, phase), spec.desired_scale)
        if len(self._sides) == 1:
            return acc
        other = lookup_acceleration(self.desired, spec.desired_index, phase + 0.5)
        return jnp.concatenate([acc, gait.scale(other, spec.desired_scale)])

    def _perturbation(self, rng: jax.Array, torque: jax.Array, left: jax.Array, peak: jax.Array | None = None):
        """Random torque pulses on the affected leg, of peak `peak` N m (None: [env.user]'s; off at 0)."""
        u = self.config.user
        if peak is None:
            if u.perturbation_torque == 0.0:
                return torque, left
            peak = u.perturbation_torque
        k_start, k_size = jax.random.split(rng)
        start = jax.random.uniform(k_start, (3,)) < u.perturbation_rate * self.control_dt
        size = jax.random.uniform(k_size, (3,), minval=-1.0, maxval=1.0) * peak
        n = max(1, int(round(u.perturbation_duration / self.control_dt)))
        new = start & (left <= 0)
        left = jnp.where(new, n, jnp.maximum(left - 1, 0))
        torque = jnp.where(new, size, jnp.where(left > 0, torque, 0.0))
        return torque, left

    def _spasticity(self, v: jax.Array, gain: jax.Array | None = None) -> jax.Array:
        """Velocity-dependent resistance beyond a threshold speed, gain `gain` (None: [env.user]'s; off at 0)."""
        u = self.config.user
        if gain is None:
            if u.spasticity_gain == 0.0:
                return jnp.zeros_like(v)
            gain = u.spasticity_gain
        excess = jnp.maximum(jnp.abs(v) - u.spasticity_threshold, 0.0)
        return -gain * jnp.sign(v) * excess

    def tracked_truth(self, state: State) -> tuple[jax.Array, jax.Array, jax.Array]:
        """True angles (rad), velocities (rad/s) and goals (rad) of the tracked joints at `state`
        (the observation may be delayed and noisy under `env.randomize`)."""
        d = state.pipeline_state
        phase = state.info["step"] * self.control_dt / state.info["stride_time"]
        goal, _ = self._tracked_goal(state.info["spec"], phase)
        return self._tracked(d.qpos, velocity=False), self._tracked(d.qvel, velocity=True), goal
