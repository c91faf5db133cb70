"""The observation layout, in one place: the env builds it, the export manifest copies it.

Layout `paper` (Rose et al. 2021): for each actuated joint, in the order of
`EnvConfig.actuated_sides` x (hip, knee, ankle), seven values:

| feature | unit |
|---|---|
| exo_torque | applied exo actuator torque / torque limit (dimensionless, in [-1, 1]) |
| exo_velocity | rad/s (the exo joint turns with the human joint) |
| angle | rad (hip flexion +, knee flexion +, ankle dorsiflexion +) |
| velocity | rad/s |
| acceleration | rad/s^2 (finite difference over the control step) |
| error | rad, desired - actual |
| goal | rad, desired angle now |

Options beyond the paper, appended in this order: gait phase (sin, cos); for each preview
step k, the goal k control steps ahead of every actuated joint (rad); the unactuated leg's
angle and velocity per joint (rad, rad/s); the vertical ground reaction force under the right
and the left foot (body weights).
"""

from __future__ import annotations

from typing import Any, Callable

from exojax.gait import JOINTS
from exojax.sim.env_config import EnvConfig

PER_JOINT = (
    ("exo_torque", "fraction of torque limit"),
    ("exo_velocity", "rad/s"),
    ("angle", "rad"),
    ("velocity", "rad/s"),
    ("acceleration", "rad/s^2"),
    ("error", "rad"),
    ("goal", "rad"),
)


def feature_indices(layout: list[dict[str, str]], sides: tuple[str, ...], feature: str) -> list[int]:
    """Positions in `layout` of `feature` (e.g. "error") of every actuated joint, in action order."""
    names = [e["name"] for e in layout]
    return [names.index(f"{j}_{s}.{feature}") for s in sides for j in JOINTS]


def observation_layout(cfg: EnvConfig) -> list[dict[str, str]]:
    """One entry per observation element: {"name": "hip_r.angle", "unit": "rad"}."""
    out = []
    tracked = [f"{j}_{s}" for s in cfg.actuated_sides for j in JOINTS]
    for joint in tracked:
        out += [{"name": f"{joint}.{feat}", "unit": unit} for feat, unit in PER_JOINT]
    if cfg.obs.phase:
        out += [{"name": "phase.sin", "unit": "1"}, {"name": "phase.cos", "unit": "1"}]
    for k in cfg.obs.preview_steps:
        out += [{"name": f"{joint}.goal_plus_{k}", "unit": "rad"} for joint in tracked]
    if cfg.obs.other_leg and cfg.actuated == "affected":
        for j in JOINTS:
            out += [{"name": f"{j}_{cfg.other_side}.angle", "unit": "rad"},
                    {"name": f"{j}_{cfg.other_side}.velocity", "unit": "rad/s"}]
    if cfg.obs.foot_force:
        out += [{"name": f"foot_{s}.vertical_grf", "unit": "body weight"} for s in ("r", "l")]
    return out


def finish_observation(parts: list[Any], cfg: EnvConfig, other_q: Any, other_v: Any, foot_force: Callable[[], Any],
                       xp: Any) -> Any:
    """`parts` + the other leg's angles / velocities and the feet's GRF where configured, concatenated,
    non-finite entries set to 0 (`xp`: numpy or jax.numpy; `foot_force()` is called only when observed)."""
    if cfg.obs.other_leg and cfg.actuated == "affected":
        parts.append(xp.stack([other_q, other_v], axis=-1).reshape(-1))
    if cfg.obs.foot_force:
        parts.append(foot_force())
    obs = xp.concatenate(parts)
    return xp.where(xp.isfinite(obs), obs, 0.0)


class ObservedEnv:
    """Sizes, layout and tracked-joint names shared by the MJX env and its native-MuJoCo twin.

    Needs `config` (EnvConfig), `_sides` (`config.actuated_sides`) and `_layout` (`observation_layout(config)`).
    """

    config: EnvConfig
    _sides: tuple[str, ...]
    _layout: list[dict[str, str]]

    @property
    def observation_size(self) -> int:
        """Length of the flat observation vector (see `observation_layout`)."""
        return len(self._layout)

    @property
    def action_size(self) -> int:
        """Per actuated joint (3 or 6): an exo torque, or the driver's offset and / or torque, in [-1, 1]."""
        return 3 * len(self._sides) * self.config.actions_per_joint

    @property
    def observation_layout(self) -> list[dict[str, str]]:
        """Name and unit of every observation element, for the export manifest."""
        return list(self._layout)

    @property
    def tracked_names(self) -> list[str]:
        """hip, knee, ankle of the affected leg; `<joint>_other` for the healthy leg when both legs are actuated."""
        return list(JOINTS) + ([f"{j}_other" for j in JOINTS] if len(self._sides) == 2 else [])
