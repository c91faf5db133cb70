"""The human + H2-like exoskeleton MJCF, composed in code with `mujoco.MjSpec`.

Tier `sagittal` (the default): a planar model of OpenSim Gait2392's lower body wearing a
hip-knee-ankle exoskeleton. Frames: MuJoCo world x forward, y left, z up; OpenSim's
(x, y, z) = (forward, up, right) maps to (x, -z, y), so every sagittal hinge turns about
-y (hip flexion +, ankle dorsiflexion +) or +y (knee flexion +). All angles are 0 in
neutral standing; `qpos = 0` stands the model on the floor (heel and toe spheres just
touching).

Bodies (mass = human + exo link, see `human_parts` / `exo_parts`): `pelvis` (pelvis +
torso HAT + exo waist and battery), per side `thigh_<s>`, `shank_<s>`, `foot_<s>`
(talus + calcn + toes + footplate). The exoskeleton is merged into the segments: its
joints are the human joints, so `exo_<joint>_<s>` and `user_<joint>_<s>` both drive the
same hinge. Modelling choices and their numbers are documented at the ModelConfig
fields and in docs/model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import mujoco
import numpy as np

from exojax.config import ConfigError
from exojax.gait import JOINTS
from exojax.sim import muscles as musc
from exojax.sim.inertia import MassPart, box_inertia, combine, fullinertia, rod_inertia

SIDES = ("r", "l")
GRAVITY = 9.81

# --- Gait2392 geometry (OpenSim's Gait2392 model), MuJoCo frame -------------------------
HIP_IN_PELVIS = (-0.0707, 0.0835, -0.0661)  # y sign: + left, - right
FEMUR_LENGTH = 0.396
TIBIA_LENGTH = 0.43
# Foot contact spheres (foot frame = ankle centre): calcn origin is 0.042 m below the
# ankle; heel / toe spheres of radius 0.025 sit under the calcaneus and under the
# metatarsal heads / toes (mtp at x = 0.13), on the exo footplate.
CONTACT_RADIUS = 0.025
HEEL_POS = (-0.04, 0.0, -0.040)
TOE_POS = (0.17, 0.0, -0.040)
ANKLE_HEIGHT = -HEEL_POS[2] + CONTACT_RADIUS  # 0.065 m: ankle centre above the floor
STANDING_HEIGHT = ANKLE_HEIGHT + TIBIA_LENGTH + FEMUR_LENGTH - HIP_IN_PELVIS[2]  # pelvis origin

# Hinge axes giving the sign conventions (positive = flexion / flexion / dorsiflexion).
AXES = {"hip": (0.0, -1.0, 0.0), "knee": (0.0, 1.0, 0.0), "ankle": (0.0, -1.0, 0.0)}


def _mj(x: float, y_os: float, z_os: float, side_sign: float = 1.0) -> tuple[float, float, float]:
    """OpenSim right-side (x, y, z) -> MuJoCo (x, -z, y); side_sign -1 mirrors to the left."""
    return (x, -z_os * side_sign, y_os)


def _mj_inertia(ixx: float, iyy: float, izz: float) -> tuple[float, float, float]:
    """OpenSim principal moments (about x, y, z) -> MuJoCo (about x, -z, y)."""
    return (ixx, izz, iyy)


def human_parts(segment: str, side: str = "r") -> list[MassPart]:
    """Gait2392 mass parts of a merged sagittal segment, in that body's MuJoCo frame."""
    s = 1.0 if side == "r" else -1.0
    if segment == "pelvis":
        return [
            MassPart("pelvis", 11.777, _mj(-0.0707, 0, 0), _mj_inertia(0.1028, 0.0871, 0.0579)),
            # torso COM (-0.03, 0.32, 0) in its frame; back joint at (-0.1007, 0.0815, 0)
            MassPart("torso", 34.2366, _mj(-0.1307, 0.4015, 0), _mj_inertia(1.474, 0.7555, 1.431)),
        ]
    if segment == "thigh":
        return [MassPart("femur", 9.3014, _mj(0, -0.17, 0), _mj_inertia(0.1339, 0.0351, 0.1412))]
    if segment == "shank":
        return [MassPart("tibia", 3.7075, _mj(0, -0.1867, 0), _mj_inertia(0.0504, 0.0051, 0.0511))]
    if segment == "foot":
        # talus at the ankle centre; calcn at (-0.0488, -0.0420, 0.0079) from the talus,
        # COM (0.1, 0.03, 0) in calcn; toes at mtp (0.1788, -0.002, 0.0011) in calcn,
        # COM (0.0346, 0.006, -0.0175) in toes.
        return [
            MassPart("talus", 0.1, (0.0, 0.0, 0.0), (0.001, 0.001, 0.001)),
            MassPart("calcn", 1.25, _mj(0.0512, -0.0120, 0.0079, s), _mj_inertia(0.0014, 0.0039, 0.0041)),
            MassPart("toes", 0.2166, _mj(0.1646, -0.0380, -0.0085, s), _mj_inertia(0.0001, 0.0002, 0.0001)),
        ]
    raise ValueError(f"unknown segment {segment!r}")


def exo_parts(segment: str, cfg: "ModelConfig", side: str = "r") -> list[MassPart]:
    """Exoskeleton link masses merged into `segment` (an assumption: see ModelConfig.exo_masses)."""
    s = 1.0 if side == "r" else -1.0
    m_waist, m_thigh, m_shank, m_foot = cfg.exo_masses
    lateral = -0.09 * s  # uprights run on the lateral side of each leg
    if segment == "pelvis":
        # waist frame + battery pack behind the pelvis, a box 0.30 x 0.36 x 0.15 m
        return [MassPart("exo_waist", m_waist, (-0.15, 0.0, 0.0), box_inertia(m_waist, (0.30, 0.36, 0.15)))]
    if segment == "thigh":
        return [MassPart("exo_thigh", m_thigh, (0.0, lateral, -0.20), rod_inertia(m_thigh, 0.40, 0.03))]
    if segment == "shank":
        return [MassPart("exo_shank", m_shank, (0.0, lateral, -0.20), rod_inertia(m_shank, 0.40, 0.03))]
    if segment == "foot":
        return [MassPart("exo_footplate", m_foot, (0.06, 0.0, -0.055), box_inertia(m_foot, (0.26, 0.10, 0.02)))]
    raise ValueError(f"unknown segment {segment!r}")


@dataclass(frozen=True)
class ModelConfig:
    """Options of the human-exoskeleton model; the defaults are the product defaults.

    Units: SI, angles in degrees in the config (radians inside the model).
    """

    tier: Literal["sagittal"] = "sagittal"
    # harness: planar pelvis (pelvis_tx, pelvis_ty, pelvis_tilt) with body-weight support;
    # fixed: pelvis welded in the air (test rig, feet clear of the floor).
    pelvis: Literal["harness", "fixed"] = "harness"
    # Body-weight support as a fraction of total weight. 0.4: clinical BWS gait training
    # starts at 30-40 % and weans down (Hesse 2003; Visintin 1998 used up to 40 %); with a
    # lower fraction the un-actuated planar trunk needs more balance from the legs.
    support_fraction: float = 0.4
    # Pitch stabiliser of the harness (pelvis_tilt spring to 0 / damper), Nm/rad, Nms/rad.
    pelvis_tilt_stiffness: float = 1000.0
    pelvis_tilt_damping: float = 100.0
    # Fore-aft damping of the harness trolley (pelvis_tx), Ns/m.
    pelvis_tx_damping: float = 50.0
    fixed_clearance: float = 0.15  # fixed mode: feet this high above the floor, m
    muscles: bool = True
    contacts: bool = True
    physics_dt: float = 0.005
    control_dt: float = 0.01
    solver: Literal["Newton", "CG"] = "Newton"
    # Newton 4 / line search 8: MJX and native MuJoCo then agree to 0.25 deg over 1 s;
    # 2 / 4 runs ~1.8x faster but the two unconverged solves drift 3.5 deg apart, and
    # 1 iteration blows up with foot contacts (docs/model.md has the measurements).
    iterations: int = 4
    ls_iterations: int = 8
    integrator: Literal["implicitfast", "Euler", "RK4"] = "implicitfast"
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    # Exo motors: joint torque = exo_gear * ctrl. gear 1 -> ctrl in Nm with ctrlrange and
    # forcerange +-exo_torque_limit; gear = limit -> normalised ctrl in [-1, 1].
    exo_torque_limit: float = 220.0
    exo_gear: float = 1.0
    # Reflected rotor inertia of each exo joint (hip, knee, ankle), kg m^2: a Maxon EC-45
    # flat class rotor (~9e-6 kg m^2) plus harmonic-drive wave generator (~1e-6) through
    # a 1:120 harmonic drive: 1e-5 * 120^2 = 0.144; the ankle drive is taken as 1:100 (0.10).
    exo_armature: tuple[float, float, float] = (0.15, 0.15, 0.10)
    # Viscous damping (Nms/rad) and Coulomb friction (Nm) of the geared drives + human joint.
    exo_damping: tuple[float, float, float] = (1.5, 1.5, 1.0)
    exo_frictionloss: tuple[float, float, float] = (2.0, 2.0, 1.5)
    # Exo link masses, kg: waist+battery on the pelvis, thigh link, shank link, footplate
    # per side (an assumption: 12.2 kg in all, H2 "about 12 kg", Bortole et al. 2015).
    exo_masses: tuple[float, float, float, float] = (4.0, 2.0, 1.5, 0.6)
    # User torque actuators (hip, knee, ankle), +-Nm: the upper end of healthy peak joint
    # moments in walking (~1.3-1.6 Nm/kg for ~75 kg) with margin; the env's PD law and its
    # randomised strength sit under this cap.
    user_torque_limit: tuple[float, float, float] = (150.0, 150.0, 120.0)
    # Mechanical range limits of the exo (deg), = the hinge ranges (human ranges are
    # wider: hip +-120, knee 0..120, ankle +-90). Healthy gait spans hip -20..40, knee
    # 0..70, ankle -25..15 deg; x1.2 scaling and sit-to-stand (hip / knee ~100) set the ends;
    # the knee stops 5 deg into hyperextension.
    hip_range_deg: tuple[float, float] = (-30.0, 105.0)
    knee_range_deg: tuple[float, float] = (-5.0, 105.0)
    ankle_range_deg: tuple[float, float] = (-35.0, 30.0)
    # Limit constraint: timeconst 0.01 s (= 2 physics steps, MuJoCo's stable minimum at
    # 5 ms), critically damped, stiff impedance: a few degrees of overrun under 220 Nm.
    limit_solref: tuple[float, float] = (0.01, 1.0)
    limit_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    # Foot contact: Hunt-Crossley-like. The impedance rises from 0.9 at touch to 0.99 at
    # 5 mm penetration (stiffness grows with depth, like k d^1.5), critically damped with
    # a 20 ms time constant so a heel strike does not bounce.
    contact_solref: tuple[float, float] = (0.02, 1.0)
    contact_solimp: tuple[float, float, float] = (0.9, 0.99, 0.005)
    friction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.support_fraction < 1.0:
            raise ValueError(f"support_fraction = {self.support_fraction}: must be in [0, 1)")
        if self.physics_dt <= 0 or self.control_dt <= 0:
            raise ValueError(f"physics_dt / control_dt must be > 0, got {self.physics_dt} / {self.control_dt}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_dt = {self.control_dt} must be a whole multiple of physics_dt = {self.physics_dt}"
            )
        if self.iterations < 1 or self.ls_iterations < 1:
            raise ValueError(f"iterations / ls_iterations must be >= 1, got {self.iterations} / {self.ls_iterations}")
        if self.exo_torque_limit <= 0 or self.exo_gear <= 0:
            raise ValueError(f"exo_torque_limit / exo_gear must be > 0, got {self.exo_torque_limit} / {self.exo_gear}")
        for name in ("exo_armature", "exo_damping", "exo_frictionloss", "exo_masses"):
            if any(v < 0 for v in getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)}: values must be >= 0")
        if any(v <= 0 for v in self.user_torque_limit):
            raise ValueError(f"user_torque_limit = {self.user_torque_limit}: values must be > 0")
        for name in ("hip_range_deg", "knee_range_deg", "ankle_range_deg"):
            lo, hi = getattr(self, name)
            if not -180 < lo < 0 < hi < 180:
                raise ValueError(f"{name} = {(lo, hi)}: need -180 < low < 0 < high < 180")
        for name in ("pelvis_tilt_stiffness", "pelvis_tilt_damping", "pelvis_tx_damping", "fixed_clearance",
                     "friction"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} = {getattr(self, name)}: must be >= 0")

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    def range_deg(self, joint: str) -> tuple[float, float]:
        """Mechanical range of `joint` (hip / knee / ankle), degrees."""
        return getattr(self, f"{joint}_range_deg")


@dataclass(frozen=True, eq=False)
class ExoModel:
    """A compiled model plus the index arrays the environment needs (host-side numpy)."""

    mj_model: mujoco.MjModel
    xml: str
    cfg: ModelConfig
    qpos_joint: dict[str, np.ndarray]  # side -> (3,) qpos addresses of hip, knee, ankle
    qvel_joint: dict[str, np.ndarray]  # side -> (3,) dof addresses
    exo_actuator: dict[str, np.ndarray]  # side -> (3,) actuator ids
    user_actuator: dict[str, np.ndarray]
    muscle_actuators: np.ndarray  # (18,) or (0,) actuator ids, order MUSCLES x (r, l)
    muscle_names: tuple[str, ...]
    foot_geoms: dict[str, np.ndarray]  # side -> (heel, toe) geom ids
    floor_geom: int
    pelvis_qpos: np.ndarray  # (3,) tx, ty, tilt addresses ((0,) when fixed)
    pelvis_qvel: np.ndarray
    joint_range: dict[str, np.ndarray]  # side -> (3, 2) radians
    n_substeps: int
    total_mass: float
    body_weight: float  # N
    segment_masses: dict[str, float] = field(default_factory=dict)  # body name -> kg


def _range_rad(cfg: ModelConfig, joint: str) -> list[float]:
    lo, hi = cfg.range_deg(joint)
    return [math.radians(lo), math.radians(hi)]


def _set_inertial(body: Any, parts: list[MassPart]) -> float:
    mass, com, inertia = combine(parts)
    body.mass = mass
    body.ipos = com.tolist()
    body.fullinertia = fullinertia(inertia)
    body.explicitinertial = True
    return mass


def _visual(body: Any, name: str, a: tuple, b: tuple, radius: float, rgba: tuple) -> None:
    body.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*a, *b], size=[radius, 0, 0],
        contype=0, conaffinity=0, rgba=list(rgba), group=1, mass=0,
    )


def build_spec(cfg: ModelConfig = ModelConfig()) -> mujoco.MjSpec:
    """The MjSpec of the model for `cfg` (compile with `.compile()`)."""
    if cfg.tier != "sagittal":
        raise ConfigError(f"tier = {cfg.tier!r}: only 'sagittal' exists")
    spec = mujoco.MjSpec()
    spec.modelname = f"exojax_{cfg.tier}_{cfg.pelvis}"
    _set_options(spec, cfg)
    _add_scene(spec.worldbody, cfg)
    pelvis, pelvis_mass = _add_pelvis(spec.worldbody, cfg)
    masses = {"pelvis": pelvis_mass}
    for side in SIDES:
        masses.update(_add_leg(pelvis, cfg, side))
    # Body-weight support: gravcomp on the pelvis lifts support_fraction * total weight.
    total = sum(masses.values())
    if cfg.pelvis == "harness":
        pelvis.gravcomp = cfg.support_fraction * total / pelvis_mass
    for side in SIDES:
        for joint in JOINTS:
            _add_motor(spec, f"exo_{joint}_{side}", f"{joint}_{side}", cfg.exo_torque_limit / cfg.exo_gear,
                       gear=cfg.exo_gear)
    for side in SIDES:
        for j, joint in enumerate(JOINTS):
            _add_motor(spec, f"user_{joint}_{side}", f"{joint}_{side}", cfg.user_torque_limit[j])
    if cfg.muscles:
        _add_muscles(spec)
    return spec


def _set_options(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    """Compiler settings (radians, explicit inertias) and the physics options of `cfg`."""
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    opt = spec.option
    opt.timestep = cfg.physics_dt
    opt.integrator = {
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "Euler": mujoco.mjtIntegrator.mjINT_EULER,
        "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    }[cfg.integrator]
    opt.solver = {"Newton": mujoco.mjtSolver.mjSOL_NEWTON, "CG": mujoco.mjtSolver.mjSOL_CG}[cfg.solver]
    opt.iterations = cfg.iterations
    opt.ls_iterations = cfg.ls_iterations
    opt.cone = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}[cfg.cone]
    opt.gravity = [0.0, 0.0, -GRAVITY]


def _add_scene(world: Any, cfg: ModelConfig) -> None:
    """Light, floor plane (in contact only with `cfg.contacts`) and the side camera."""
    world.add_light(name="sun", pos=[0, -2, 3], dir=[0, 0.5, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], rgba=[0.8, 0.8, 0.8, 1],
        contype=0, conaffinity=1 if cfg.contacts else 0, condim=3, friction=[cfg.friction, 0.005, 0.0001],
    )
    world.add_camera(name="side", pos=[0.3, -3.2, 0.9], xyaxes=[1, 0, 0, 0, 0, 1])


def _add_pelvis(world: Any, cfg: ModelConfig) -> tuple[Any, float]:
    """The pelvis + torso body (with the harness's planar joints) and its mass."""
    height = STANDING_HEIGHT + (cfg.fixed_clearance if cfg.pelvis == "fixed" else 0.0)
    pelvis = world.add_body(name="pelvis", pos=[0.0, 0.0, height])
    pelvis_mass = _set_inertial(pelvis, human_parts("pelvis") + exo_parts("pelvis", cfg))
    if cfg.pelvis == "harness":
        pelvis.add_joint(name="pelvis_tx", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0],
                         damping=cfg.pelvis_tx_damping)
        pelvis.add_joint(name="pelvis_ty", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
        pelvis.add_joint(name="pelvis_tilt", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0],
                         stiffness=cfg.pelvis_tilt_stiffness, damping=cfg.pelvis_tilt_damping)
    _visual(pelvis, "pelvis_geom", (-0.07, -0.09, -0.03), (-0.07, 0.09, -0.03), 0.07, (0.85, 0.7, 0.6, 1))
    _visual(pelvis, "torso_geom", (-0.11, 0, 0.1), (-0.13, 0, 0.55), 0.11, (0.85, 0.7, 0.6, 1))
    _visual(pelvis, "head_geom", (-0.12, 0, 0.72), (-0.12, 0, 0.74), 0.1, (0.85, 0.7, 0.6, 1))
    _visual(pelvis, "exo_waist_geom", (-0.18, -0.12, 0.0), (-0.18, 0.12, 0.0), 0.06, (0.2, 0.3, 0.6, 1))
    return pelvis, pelvis_mass


def _add_leg(pelvis: Any, cfg: ModelConfig, side: str) -> dict[str, float]:
    """Thigh, shank and foot of one leg (human + exo masses), its hinges and heel / toe spheres; body -> kg."""
    s = 1.0 if side == "r" else -1.0
    hip = (HIP_IN_PELVIS[0], -HIP_IN_PELVIS[1] * s, HIP_IN_PELVIS[2])
    masses = {}
    thigh = pelvis.add_body(name=f"thigh_{side}", pos=list(hip))
    masses[f"thigh_{side}"] = _set_inertial(thigh, human_parts("thigh", side) + exo_parts("thigh", cfg, side))
    shank = thigh.add_body(name=f"shank_{side}", pos=[0, 0, -FEMUR_LENGTH])
    masses[f"shank_{side}"] = _set_inertial(shank, human_parts("shank", side) + exo_parts("shank", cfg, side))
    foot = shank.add_body(name=f"foot_{side}", pos=[0, 0, -TIBIA_LENGTH])
    masses[f"foot_{side}"] = _set_inertial(foot, human_parts("foot", side) + exo_parts("foot", cfg, side))

    for j, (joint, body) in enumerate(zip(JOINTS, (thigh, shank, foot))):
        body.add_joint(
            name=f"{joint}_{side}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(AXES[joint]),
            range=_range_rad(cfg, joint), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=cfg.exo_armature[j], damping=cfg.exo_damping[j],
            frictionloss=cfg.exo_frictionloss[j],
            solref_limit=list(cfg.limit_solref), solimp_limit=[*cfg.limit_solimp, 0.5, 2.0],
        )
    skin = (0.85, 0.7, 0.6, 1) if side == "r" else (0.75, 0.6, 0.5, 1)
    exo = (0.2, 0.3, 0.6, 1)
    _visual(thigh, f"thigh_{side}_geom", (0, 0, 0), (0, 0, -FEMUR_LENGTH), 0.06, skin)
    _visual(thigh, f"exo_thigh_{side}_geom", (0, -0.09 * s, -0.05), (0, -0.09 * s, -0.35), 0.015, exo)
    _visual(shank, f"shank_{side}_geom", (0, 0, 0), (0, 0, -TIBIA_LENGTH), 0.045, skin)
    _visual(shank, f"exo_shank_{side}_geom", (0, -0.09 * s, -0.05), (0, -0.09 * s, -0.38), 0.015, exo)
    _visual(foot, f"foot_{side}_geom", HEEL_POS, TOE_POS, 0.03, skin)
    for name, pos in (("heel", HEEL_POS), ("toe", TOE_POS)):
        foot.add_geom(
            name=f"{name}_{side}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[CONTACT_RADIUS, 0, 0],
            pos=list(pos), contype=1 if cfg.contacts else 0, conaffinity=0, condim=3,
            friction=[cfg.friction, 0.005, 0.0001], solref=list(cfg.contact_solref),
            solimp=[*cfg.contact_solimp, 0.5, 2.0], rgba=[0.1, 0.1, 0.1, 1], group=2, mass=0,
        )
    return masses


def _add_motor(spec: mujoco.MjSpec, name: str, joint: str, limit: float, gear: float | None = None) -> None:
    """A torque motor on `joint` whose control and force are both capped at +-`limit` (actuator units)."""
    a = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    a.set_to_motor()
    if gear is not None:
        a.gear = [gear, 0, 0, 0, 0, 0]
    a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.ctrlrange = [-limit, limit]
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = [-limit, limit]


def _add_muscles(spec: mujoco.MjSpec) -> None:
    """The 18 passive Hill-type muscles (9 per leg), each on its own joint-wrapping tendon."""
    fpmax, lmax = musc.passive_params()
    for side in SIDES:
        for m in musc.MUSCLES:
            tendon = spec.add_tendon(name=f"mt_{m.name}_{side}")
            for joint, coef in zip(JOINTS, m.arm):
                if coef != 0.0:
                    tendon.wrap_joint(f"{joint}_{side}", coef)
            a = spec.add_actuator(name=f"{m.name}_{side}", target=tendon.name,
                                  trntype=mujoco.mjtTrn.mjTRN_TENDON)
            a.set_to_muscle(timeconst=[0.01, 0.04], tausmooth=0.0, range=list(musc.OPERATING_RANGE),
                            force=m.f0, lmax=lmax, vmax=10.0, fpmax=fpmax)
            a.lengthrange = list(musc.length_range(m))


def build_model(cfg: ModelConfig = ModelConfig()) -> ExoModel:
    """Compile the model for `cfg` and collect the env's index arrays."""
    spec = build_spec(cfg)
    m = spec.compile()
    xml = spec.to_xml()
    jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    aid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)  # noqa: E731
    gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
    arr = lambda xs: np.asarray(xs, dtype=np.int32)  # noqa: E731
    qpos = {s: arr([m.jnt_qposadr[jid(f"{j}_{s}")] for j in JOINTS]) for s in SIDES}
    qvel = {s: arr([m.jnt_dofadr[jid(f"{j}_{s}")] for j in JOINTS]) for s in SIDES}
    exo = {s: arr([aid(f"exo_{j}_{s}") for j in JOINTS]) for s in SIDES}
    user = {s: arr([aid(f"user_{j}_{s}") for j in JOINTS]) for s in SIDES}
    names = tuple(f"{mm.name}_{s}" for s in SIDES for mm in musc.MUSCLES) if cfg.muscles else ()
    pel = ("pelvis_tx", "pelvis_ty", "pelvis_tilt") if cfg.pelvis == "harness" else ()
    total = float(m.body_mass.sum())
    seg = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b): float(m.body_mass[b]) for b in range(1, m.nbody)}
    return ExoModel(
        mj_model=m, xml=xml, cfg=cfg, qpos_joint=qpos, qvel_joint=qvel,
        exo_actuator=exo, user_actuator=user,
        muscle_actuators=arr([aid(n) for n in names]), muscle_names=names,
        foot_geoms={s: arr([gid(f"heel_{s}"), gid(f"toe_{s}")]) for s in SIDES},
        floor_geom=gid("floor"),
        pelvis_qpos=arr([m.jnt_qposadr[jid(n)] for n in pel]),
        pelvis_qvel=arr([m.jnt_dofadr[jid(n)] for n in pel]),
        joint_range={s: np.radians(np.array([cfg.range_deg(j) for j in JOINTS])) for s in SIDES},
        n_substeps=cfg.n_substeps, total_mass=total, body_weight=total * GRAVITY,
        segment_masses=seg,
    )


def foot_vertical_force(model: ExoModel, mjx_data: Any) -> Any:
    """Vertical ground reaction force per foot, (2,) [r, l] newtons, from MJX contact data.

    jit- and vmap-able (the model is static). MJX keeps every candidate contact (heel /
    toe sphere x floor) in a fixed-size table (`data._impl.contact`, JAX backend) whose
    rows point at their constraint rows (`efc_address`; -1 when none). The contact-frame
    force is decoded as `mujoco.mjx`'s `support.contact_force` does (pyramidal: normal =
    sum of the facet forces, tangent_i = (f_2i - f_2i+1) mu_i; elliptic: the rows
    themselves), rotated to the world frame, and its z component summed per foot,
    signed so a floor pushing the foot up is positive. Inactive contacts carry zero force.
    """
    import jax.numpy as jp

    contact = mjx_data._impl.contact
    efc_force = mjx_data._impl.efc_force
    ncon = contact.geom.shape[0]
    if ncon == 0:
        return jp.zeros(2, dtype=efc_force.dtype)
    dim = 3  # every foot sphere has condim 3
    adr = contact.efc_address
    if model.cfg.cone == "pyramidal":
        rows = efc_force[jp.clip(adr, 0)[:, None] + jp.arange(2 * (dim - 1))[None]]  # (ncon, 4)
        normal = rows.sum(-1)
        tangent = (rows[:, 0::2] - rows[:, 1::2]) * contact.friction[:, : dim - 1]
    else:
        rows = efc_force[jp.clip(adr, 0)[:, None] + jp.arange(dim)[None]]
        normal, tangent = rows[:, 0], rows[:, 1:]
    f_local = jp.concatenate([normal[:, None], tangent], axis=-1)  # (ncon, 3)
    f_world_z = jp.einsum("ci,ci->c", f_local, contact.frame[:, :, 2])
    f_world_z = f_world_z * (adr >= 0)
    out = []
    for side in SIDES:
        ids = jp.asarray(model.foot_geoms[side])
        on2 = jp.isin(contact.geom[:, 1], ids)  # force acts on geom2 along +normal
        on1 = jp.isin(contact.geom[:, 0], ids)
        out.append(jp.sum(f_world_z * (on2.astype(f_world_z.dtype) - on1.astype(f_world_z.dtype))))
    return jp.stack(out)


def foot_vertical_force_native(model: ExoModel, data: mujoco.MjData) -> np.ndarray:
    """The same (2,) [r, l] vertical GRF from a native `mujoco.MjData` (for sim-to-sim checks)."""
    out = np.zeros(2)
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for k, side in enumerate(SIDES):
            if c.geom1 in model.foot_geoms[side] or c.geom2 in model.foot_geoms[side]:
                mujoco.mj_contactForce(model.mj_model, data, i, f6)
                world = f6[:3] @ c.frame.reshape(3, 3)
                out[k] += world[2] if c.geom2 in model.foot_geoms[side] else -world[2]
    return out
