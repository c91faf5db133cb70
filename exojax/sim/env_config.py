"""Configuration of the exoskeleton gait environment (frozen, validated at construction)."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from exojax.sim.model import ModelConfig

Side = Literal["r", "l"]


def _range(name: str, value: tuple[float, float], lo: float, hi: float, *, open_lo: bool = False) -> None:
    a, b = value
    if not (math.isfinite(a) and math.isfinite(b)) or a > b:
        raise ValueError(f"{name} = {value}: need two finite numbers, low <= high")
    if (a <= lo if open_lo else a < lo) or b > hi:
        left = "(" if open_lo else "["
        raise ValueError(f"{name} = {value}: must lie in {left}{lo}, {hi}]")


@dataclasses.dataclass(frozen=True)
class UserConfig:
    """The simulated user: PD toward their own pattern, gains drawn per episode.

    Affected leg: PD toward the scaled post-stroke baseline; other leg: PD toward the desired
    pattern half a cycle later (the healthy side). Gains and torque limit are uniform draws:
    users differ in strength. Options beyond the paper, off by default: torque
    perturbations (random pulses) and spasticity (resistance growing with joint speed).
    """

    kp_range: tuple[float, float] = (100.0, 300.0)  # N m / rad
    kd_range: tuple[float, float] = (5.0, 15.0)  # N m s / rad
    torque_limit_range: tuple[float, float] = (40.0, 100.0)  # N m, per joint
    healthy_leg_scaled: bool = False  # healthy side follows the scaled (True) or plain desired
    perturbation_torque: float = 0.0  # N m peak of a random pulse; 0 = off
    perturbation_rate: float = 1.0  # expected pulses per second per joint
    perturbation_duration: float = 0.1  # s
    spasticity_gain: float = 0.0  # N m s / rad beyond the threshold speed; 0 = off
    spasticity_threshold: float = 1.0  # rad/s
    # The user's torque is recomputed every update_dt seconds and held in between, so the
    # user is the same person at every physics_dt (it must be a whole multiple of
    # model.physics_dt and divide model.control_dt). 5 ms: a fast spinal loop.
    update_dt: float = 0.005

    def __post_init__(self) -> None:
        _range("user.kp_range", self.kp_range, 0.0, 1e5)
        _range("user.kd_range", self.kd_range, 0.0, 1e4)
        _range("user.torque_limit_range", self.torque_limit_range, 0.0, 1e4, open_lo=True)
        for name in ("perturbation_torque", "perturbation_rate", "spasticity_gain", "spasticity_threshold"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"user.{name} = {getattr(self, name)}: must be >= 0")
        if not self.perturbation_duration > 0.0:
            raise ValueError(f"user.perturbation_duration = {self.perturbation_duration}: must be > 0")
        if not (self.update_dt > 0.0 and math.isfinite(self.update_dt)):
            raise ValueError(f"user.update_dt = {self.update_dt}: must be a positive number of seconds")


@dataclasses.dataclass(frozen=True)
class ObsConfig:
    """Observation layout. `paper` = per actuated joint: exo torque and velocity, angle,
    velocity, acceleration, error, goal. The extras are beyond the paper and off by default."""

    phase: bool = False  # sin, cos of the gait phase
    preview_steps: tuple[int, ...] = ()  # goals this many control steps ahead
    other_leg: bool = False  # angle and velocity of the unactuated leg's joints
    # Vertical ground reaction force under each foot (r, l) in body weights: what a foot-sole
    # sensor of the exo gives. Stance and swing are different control problems at the ankle
    # (in stance the foot is held by the floor); without it the policy can only infer the
    # contact state from the gait phase, whose timing differs from person to person.
    foot_force: bool = False
    # Training only: the observed phase is off by a per-episode constant, uniform +-phase_noise
    # (cycles). A worn exo estimates the phase from its sensors (heel strike, stride time) with
    # errors of a few % of the cycle, and a policy that times its torques by an exact phase
    # fails on people whose events come at other phases; the goal and its preview stay exact.
    # Evaluation specs observe the true phase.
    phase_noise: float = 0.0

    def __post_init__(self) -> None:
        if any(k <= 0 for k in self.preview_steps):
            raise ValueError(f"obs.preview_steps = {self.preview_steps}: steps ahead must be >= 1")
        if not 0.0 <= self.phase_noise <= 0.5:
            raise ValueError(f"obs.phase_noise = {self.phase_noise}: must lie in [0, 0.5] (cycles)")
        if self.phase_noise and not self.phase:
            raise ValueError("obs.phase_noise > 0 needs obs.phase = true (there is no phase to disturb)")


@dataclasses.dataclass(frozen=True)
class AugmentConfig:
    """Desired-pattern augmentation for training (beyond the paper; off by default).

    With `probability` p an episode's desired pattern is not one of the set's patterns but a
    new one: a blend (1 - w) * a + w * b of two patterns of the set (w uniform in [0, 1],
    stride time blended the same way) plus a constant offset per joint, uniform in
    +-`offset_deg`, then scaled as usual. Fifteen training patterns teach a policy those
    fifteen curves; unseen people differ in shape and in their neutral posture (the Stage 2
    patterns with the largest errors lie outside the training set's hip and ankle ranges),
    so the policy has to learn to track curves it has not memorised. Evaluation specs never
    carry augmentation; what it did: docs/results/README.md (Ablations, `augment_*`).
    """

    probability: float = 0.0  # share of training episodes that get an augmented pattern
    blend: bool = True  # blend two patterns (False: offset only)
    offset_deg: float = 0.0  # constant per-joint offset, uniform +-, degrees

    def __post_init__(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"augment.probability = {self.probability}: must lie in [0, 1]")
        if not 0.0 <= self.offset_deg <= 30.0:
            raise ValueError(f"augment.offset_deg = {self.offset_deg}: must lie in [0, 30]")

    @property
    def enabled(self) -> bool:
        """Whether training episodes carry augmentation fields at all."""
        return self.probability > 0.0 and (self.blend or self.offset_deg > 0.0)


# Joint PD gains per joint (hip, knee, ankle) found by the grid search on the training
# patterns (`exojax.eval.tune`; every grid point in docs/results/baselines/pd_grid.csv): the
# `pd` baseline controller and the residual policy's prior.
PD_KP = (9600.0, 4800.0, 2400.0)  # N m / rad
PD_KD = (40.0, 10.0, 5.0)  # N m s / rad


@dataclasses.dataclass(frozen=True)
class ResidualConfig:
    """A residual policy on a PD prior (beyond the paper; off by default).

    On: the exo command is clip(pd(obs) + scale * a, -1, 1), where pd(obs) is the `pd`
    baseline's action (kp * error - kd * velocity over the torque limit, clipped) and a in
    [-1, 1] the actor's output. The policy learns a correction to a controller that already
    tracks, and away from its training data it degrades toward PD instead of toward
    whatever an MLP extrapolates (docs/results/README.md, Ablations: `residual_pd`). The
    env itself always takes total commands; training wraps it (`ResidualPDWrapper`) and the
    exported policy carries the prior in its manifest, so `exojax.policy` returns the total
    command.
    """

    enabled: bool = False
    scale: float = 0.5  # the residual's authority, as a fraction of the torque limit
    # Per joint (hip, knee, ankle) instead of `scale` when given, e.g. a prior on the ankle
    # alone: kp = [0, 0, g], kd = [0, 0, d], joint_scale = [1, 1, 0.5] (hip and knee then act
    # exactly as a plain policy).
    joint_scale: tuple[float, ...] = ()
    kp: tuple[float, float, float] = PD_KP
    kd: tuple[float, float, float] = PD_KD

    def __post_init__(self) -> None:
        if not 0.0 < self.scale <= 2.0:
            raise ValueError(f"residual.scale = {self.scale}: must lie in (0, 2]")
        if self.joint_scale and (len(self.joint_scale) != 3 or any(not 0.0 < x <= 2.0 for x in self.joint_scale)):
            raise ValueError(f"residual.joint_scale = {list(self.joint_scale)}: give 3 values (hip, knee, ankle), "
                             "each in (0, 2], or leave it empty to use residual.scale")
        if any(not g >= 0.0 for g in (*self.kp, *self.kd)):
            raise ValueError(f"residual.kp = {self.kp}, residual.kd = {self.kd}: gains must be >= 0")

    @property
    def scales(self) -> tuple[float, float, float]:
        """The residual's authority per joint (hip, knee, ankle)."""
        return tuple(self.joint_scale) if self.joint_scale else (self.scale,) * 3


# Gains of the physics-rate driver per joint (hip, knee, ankle) for physics_dt = 1 ms:
# the grid search of `exojax.eval.tune --drive impedance` on the training patterns.
DRIVER_KP = (100000.0, 100000.0, 50000.0)  # N m / rad
DRIVER_KD = (200.0, 200.0, 100.0)  # N m s / rad


@dataclasses.dataclass(frozen=True)
class DriverConfig:
    """The exo's motor driver for `env.drive = "impedance"`: a PD on the desired trajectory
    run every physics step, the policy's action a setpoint offset and / or a feedforward torque.

    tau = clip(kp (q_goal(t) + offset - q) + kd (v_goal(t) - v) + tau_ff, +-torque limit), with
    q_goal, v_goal the scaled desired pattern at the end of the physics step. The action of a
    joint maps [-1, 1] to +-offset_range_deg and / or +-torque_range (`action`), one value for
    every joint or one per joint (hip, knee, ankle; 0 leaves that joint to the driver alone); with
    "offset+torque" the action vector is all offsets, then all torques. `action_expo` e (one value,
    or one per joint) bends the map as a radio-control "expo" does, a -> (1 - e) a + e a^3: full
    range at +-1, a slope of 1 - e near 0, so the same actor error moves the setpoint e.g. 5x less
    where the driver alone already tracks (e = 0.8), while the policy keeps its authority where
    the motor saturates. `damping = "explicit"`
    evaluates the whole law at the start of each physics step, so the torque limit holds
    exactly. "implicit" moves the -kd v term into the exo actuator's velocity bias, which the
    implicitfast integrator treats implicitly (stable at any kd), but MJX keeps that implicit
    damping while the motor saturates, where native MuJoCo drops it: a saturated MJX joint then
    moves as if it had kd * physics_dt of extra inertia, and the two engines part.
    """

    action: Literal["offset", "torque", "offset+torque"] = "offset"
    offset_range_deg: float | tuple[float, float, float] = 0.5
    torque_range: float | tuple[float, float, float] = 50.0  # N m
    action_expo: float | tuple[float, float, float] = 0.0  # 0: linear
    kp: tuple[float, float, float] = DRIVER_KP
    kd: tuple[float, float, float] = DRIVER_KD
    damping: Literal["implicit", "explicit"] = "explicit"
    # The feedback law the driver runs. "pd" (above) is what a policy stands on; the
    # model-based baselines run at the same rate: "computed-torque" (the simulator's own
    # model, the user's torque unknown) and "oracle" (computed torque that also knows the
    # user's torque at each physics step: the floor of a model-based controller here).
    # Computed torque: qacc_ref = qdd_goal + wn^2 (q_goal - q) + 2 zeta wn (v_goal - v).
    feedback: Literal["pd", "computed-torque", "oracle"] = "pd"
    ct_wn: tuple[float, float, float] = (400.0, 400.0, 400.0)  # rad/s (`exojax.eval.tune --drive impedance`)
    ct_zeta: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if self.feedback not in ("pd", "computed-torque", "oracle"):
            raise ValueError(f"driver.feedback = {self.feedback!r}: must be 'pd', 'computed-torque' or 'oracle'")
        for name in ("ct_wn", "ct_zeta"):
            g = getattr(self, name)
            if len(g) != 3 or any(not (x > 0.0 and math.isfinite(x)) for x in g):
                raise ValueError(f"driver.{name} = {list(g)}: give 3 finite values > 0 (hip, knee, ankle)")
        if self.action not in ("offset", "torque", "offset+torque"):
            raise ValueError(f"driver.action = {self.action!r}: must be 'offset', 'torque' or 'offset+torque'")
        if self.damping not in ("implicit", "explicit"):
            raise ValueError(f"driver.damping = {self.damping!r}: must be 'implicit' or 'explicit'")
        for name, top, unit in (("offset_range_deg", 45.0, "deg"), ("torque_range", math.inf, "N m")):
            value = getattr(self, name)
            r = self.joint_range(name)
            if len(r) != 3 or any(not 0.0 <= x <= top or math.isnan(x) for x in r) or max(r) <= 0.0:
                raise ValueError(f"driver.{name} = {value!r}: give one value or 3 (hip, knee, ankle) in "
                                 f"[0, {top:g}] {unit}, at least one above 0")
        e = self.joint_range("action_expo")
        if len(e) != 3 or any(not 0.0 <= x < 1.0 for x in e):
            raise ValueError(f"driver.action_expo = {self.action_expo!r}: give one value or 3 (hip, knee, ankle) "
                             "in [0, 1)")
        for name in ("kp", "kd"):
            g = getattr(self, name)
            if len(g) != 3 or any(not (x >= 0.0 and math.isfinite(x)) for x in g):
                raise ValueError(f"driver.{name} = {list(g)}: give 3 finite gains >= 0 (hip, knee, ankle)")

    def joint_range(self, name: str) -> tuple[float, ...]:
        """`offset_range_deg`, `torque_range` or `action_expo` per joint (hip, knee, ankle)."""
        value = getattr(self, name)
        return tuple(float(x) for x in value) if isinstance(value, tuple) else (float(value),) * 3

    @property
    def actions_per_joint(self) -> int:
        """1 (offset or torque) or 2 (offset and torque)."""
        return 2 if self.action == "offset+torque" else 1

    def expo_per_action(self, sides: int) -> tuple[float, ...]:
        """`action_expo` per action: hip, knee, ankle tiled over `sides` actuated legs, for the offsets
        and then the torques (the action vector's order)."""
        return self.joint_range("action_expo") * sides * self.actions_per_joint

    def scale_per_action(self, sides: int) -> tuple[float, ...]:
        """Physical value of action +1 per action: the setpoint offsets (rad) and then the feedforward
        torques (N m), each hip, knee, ankle tiled over `sides` actuated legs (the action vector's order)."""
        per = {"offset": tuple(math.radians(x) for x in self.joint_range("offset_range_deg")),
               "torque": self.joint_range("torque_range")}
        return tuple(x for kind in self.action.split("+") for x in per[kind] * sides)


# Scale ranges of `RandomizeConfig`: (field, lowest allowed low end, open at 0, largest high end).
_SCALES = (
    ("mass_scale_range", 0.0, True, 10.0),
    ("damping_scale_range", 0.0, False, 100.0),
    ("frictionloss_scale_range", 0.0, False, 100.0),
    ("armature_scale_range", 0.0, False, 100.0),
    ("floor_friction_scale_range", 0.0, True, 10.0),
    ("torque_scale_range", 0.0, True, 10.0),
    ("user_gain_scale_range", 0.0, False, 100.0),
    ("user_torque_scale_range", 0.0, True, 100.0),
)
# Seconds ranges (whole multiples of model.control_dt, checked by EnvConfig) and noise SDs.
_DELAYS = ("obs_latency_range", "control_delay_range")
_NOISES = (("angle_noise_deg_range", 90.0), ("velocity_noise_deg_s_range", 1e4))


@dataclasses.dataclass(frozen=True)
class RandomizeConfig:
    """Domain randomisation for sim-to-real, drawn per episode at reset (beyond the paper; off).

    Every field is a uniform range [low, high]; low = high fixes the value, and the defaults
    (scales 1, delays and noise 0) are the nominal env, bitwise. The draws live in the
    episode spec (`exojax.sim.randomize.Randomization`), so an evaluation can set any value
    for an episode. What each factor acts on:

    - mass: each segment body (pelvis, thighs, shanks, feet) gets its own factor on its mass
      and its rotational inertia (a lighter or denser segment of the same shape); the harness
      lifts a fixed share of the pelvis body's weight, so it scales with the pelvis factor.
    - damping, frictionloss, armature: the six hip / knee / ankle hinges (drive + joint), each
      its own factor on `model.exo_damping`, `exo_frictionloss`, `exo_armature`.
    - floor friction: one factor per episode on the sliding friction of the foot-floor
      contact (the floor and the heel / toe spheres together: MuJoCo takes the larger one).
    - torque: exo command -> applied torque, one factor per actuated motor (a torque
      constant off its datasheet); the applied torque stays within the motor's range.
    - latency (observation) and control delay: whole control steps (seconds here, multiples of
      `model.control_dt`); the controller sees the observation of k steps ago, its command
      acts j steps later. The physics-rate impedance driver reads its own encoders undelayed.
    - sensor noise: Gaussian, SD drawn per episode, fresh every control step, on the observed
      joint angles (and so the errors) and velocities; accelerations and goals stay exact.
    - user: their PD gains (kp, kd) and their torque limit (with the range of their torque
      actuators) scaled, e.g. beyond the training range of [env.user].
    The plant is what changes: model-based controllers keep the nominal model.
    """

    mass_scale_range: tuple[float, float] = (1.0, 1.0)
    damping_scale_range: tuple[float, float] = (1.0, 1.0)
    frictionloss_scale_range: tuple[float, float] = (1.0, 1.0)
    armature_scale_range: tuple[float, float] = (1.0, 1.0)
    floor_friction_scale_range: tuple[float, float] = (1.0, 1.0)
    torque_scale_range: tuple[float, float] = (1.0, 1.0)
    obs_latency_range: tuple[float, float] = (0.0, 0.0)  # s
    control_delay_range: tuple[float, float] = (0.0, 0.0)  # s
    angle_noise_deg_range: tuple[float, float] = (0.0, 0.0)  # SD, deg
    velocity_noise_deg_s_range: tuple[float, float] = (0.0, 0.0)  # SD, deg/s
    user_gain_scale_range: tuple[float, float] = (1.0, 1.0)
    user_torque_scale_range: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name, lo, open_lo, hi in _SCALES:
            _range(f"env.randomize.{name}", getattr(self, name), lo, hi, open_lo=open_lo)
        for name in _DELAYS:
            _range(f"env.randomize.{name}", getattr(self, name), 0.0, 1.0)
        for name, hi in _NOISES:
            _range(f"env.randomize.{name}", getattr(self, name), 0.0, hi)

    @property
    def enabled(self) -> bool:
        """Whether any field differs from the nominal env (the episode spec then carries draws)."""
        return self != RandomizeConfig()


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an exoskeleton gait training distribution."""

    desired_set: str = "desired"  # set name under datasets/ or a folder path
    # Training-only desired patterns drawn beside desired_set ("" = none), for example
    # "desired_trials": the individual leg curves behind the desired group means. Evaluation
    # builds its envs with explicit pattern sets, so these never enter a Stage table.
    extra_desired_set: str = ""
    extra_desired_probability: float = 0.5  # share of training episodes drawn from it
    baseline_set: str = "baseline"
    scale_range: tuple[float, float] = (0.5, 1.2)
    baseline_scale_range: tuple[float, float] = (0.5, 1.2)
    actuated: Literal["affected", "both"] = "affected"
    affected_side: Side = "r"
    torque_limit: float = 220.0  # N m, exo actuators
    reset_noise_deg: float = 1.0  # uniform +- on each joint angle at reset
    reset_vel_noise: float = 0.05  # rad/s, uniform +-
    w_tracking: float = 5.0
    w_band: float = 1.0
    joint_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    band_deg: float = 20.0
    # A physics blow-up ends the episode as a failure. Its reward is the tracking term of a
    # 1 rad error on every tracked joint for each remaining step, so ending early never pays.
    failure_error_rad: float = 1.0
    contact_threshold: float = 20.0  # N of vertical force that counts as foot contact
    # What the policy commands: "torque" = exo joint torques held for a control step (the
    # paper's); "impedance" = setpoint offsets / feedforward torques of the physics-rate driver.
    drive: Literal["torque", "impedance"] = "torque"
    driver: DriverConfig = DriverConfig()
    obs: ObsConfig = ObsConfig()
    augment: AugmentConfig = AugmentConfig()
    residual: ResidualConfig = ResidualConfig()
    user: UserConfig = UserConfig()
    randomize: RandomizeConfig = RandomizeConfig()
    model: ModelConfig = ModelConfig()

    def __post_init__(self) -> None:
        _range("env.scale_range", self.scale_range, 0.0, 2.0, open_lo=True)
        _range("env.baseline_scale_range", self.baseline_scale_range, 0.0, 2.0, open_lo=True)
        if self.actuated not in ("affected", "both"):
            raise ValueError(f"env.actuated = {self.actuated!r}: must be 'affected' or 'both'")
        if self.affected_side not in ("r", "l"):
            raise ValueError(f"env.affected_side = {self.affected_side!r}: must be 'r' or 'l'")
        if not (self.torque_limit > 0.0 and math.isfinite(self.torque_limit)):
            raise ValueError(f"env.torque_limit = {self.torque_limit}: must be a positive number of N m")
        for name in ("reset_noise_deg", "reset_vel_noise", "w_tracking", "w_band", "band_deg",
                     "failure_error_rad", "contact_threshold"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"env.{name} = {getattr(self, name)}: must be >= 0")
        if not 0.0 <= self.extra_desired_probability <= 1.0:
            raise ValueError(f"env.extra_desired_probability = {self.extra_desired_probability}: must lie in [0, 1]")
        if any(w < 0 for w in self.joint_weights):
            raise ValueError(f"env.joint_weights = {self.joint_weights}: must be >= 0")
        if self.drive not in ("torque", "impedance"):
            raise ValueError(f"env.drive = {self.drive!r}: must be 'torque' or 'impedance'")
        if self.drive == "impedance" and self.residual.enabled:
            raise ValueError("env.residual.enabled = true needs env.drive = 'torque' (the impedance driver "
                             "already is the PD prior)")
        checks = (("env.user.update_dt", self.user.update_dt, "env.model.physics_dt", self.model.physics_dt),
                  ("env.model.control_dt", self.model.control_dt, "env.user.update_dt", self.user.update_dt))
        for name, value, base_name, base in checks:
            ratio = value / base
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ValueError(f"{name} = {value} must be a whole multiple of {base_name} = {base} "
                                 "(the user's torque is held for whole physics steps within a control step)")
        for name in _DELAYS:  # delay lines hold whole control steps
            for value in getattr(self.randomize, name):
                ratio = value / self.model.control_dt
                if abs(ratio - round(ratio)) > 1e-6:
                    raise ValueError(f"env.randomize.{name} = {list(getattr(self.randomize, name))}: {value} s is not "
                                     f"a whole multiple of env.model.control_dt = {self.model.control_dt} s")

    def delay_steps(self, name: str) -> tuple[int, int]:
        """`randomize.obs_latency_range` or `control_delay_range` in whole control steps."""
        return tuple(int(round(v / self.model.control_dt)) for v in getattr(self.randomize, name))

    @property
    def user_substeps(self) -> int:
        """Physics steps per update of the user's torque."""
        return int(round(self.user.update_dt / self.model.physics_dt))

    @property
    def actions_per_joint(self) -> int:
        """Actions per actuated joint: 1 (torque drive) or the driver's 1 or 2."""
        return self.driver.actions_per_joint if self.drive == "impedance" else 1

    @property
    def other_side(self) -> Side:
        """The healthy side."""
        return "l" if self.affected_side == "r" else "r"

    @property
    def actuated_sides(self) -> tuple[Side, ...]:
        """Sides whose exo joints the policy drives, affected first."""
        return (self.affected_side,) if self.actuated == "affected" else (self.affected_side, self.other_side)
