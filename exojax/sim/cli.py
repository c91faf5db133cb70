"""`exojax model`: write the MJCF of a model configuration, or describe it."""

from __future__ import annotations

import argparse
from pathlib import Path

from exojax.config import ConfigError

HELP = "write the human-exoskeleton MJCF (--xml OUT.xml), describe it (--describe) or draw it (--figure OUT.png)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options map onto ModelConfig fields; --set field=value reaches the rest."""
    parser.add_argument("--pelvis", choices=["harness", "fixed"], default=None)
    parser.add_argument("--support-fraction", type=float, default=None, help="harness body-weight support (0-1)")
    parser.add_argument("--no-muscles", action="store_true", help="leave out the 18 passive muscles")
    parser.add_argument("--no-contacts", action="store_true", help="no foot-floor contact")
    parser.add_argument("--physics-dt", type=float, default=None)
    parser.add_argument("--iterations", type=int, default=None, help="solver iterations")
    parser.add_argument("--ls-iterations", type=int, default=None, help="line-search iterations")
    parser.add_argument("--integrator", choices=["implicitfast", "Euler", "RK4"], default=None)
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML file with a [model] table or bare ModelConfig keys")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a ModelConfig field")
    parser.add_argument("--xml", type=Path, default=None, help="write the self-contained MJCF here")
    parser.add_argument("--describe", action="store_true", help="print bodies, joints and actuators")
    parser.add_argument("--figure", type=Path, default=None, metavar="OUT.png",
                        help="draw the model from the side after 1 s at zero controls (docs/model_standing.png)")


def config_from_args(args: argparse.Namespace):
    """The ModelConfig the options describe (file, then flags, then --set)."""
    from exojax.config import apply_overrides, from_dict, load_toml
    from exojax.sim.model import ModelConfig

    data: dict = {}
    source = "command line"
    if args.config is not None:
        raw = load_toml(args.config)
        data = raw.get("model", raw)
        source = str(args.config)
    flags = {
        "pelvis": args.pelvis, "support_fraction": args.support_fraction, "physics_dt": args.physics_dt,
        "iterations": args.iterations, "ls_iterations": args.ls_iterations, "integrator": args.integrator,
    }
    data.update({k: v for k, v in flags.items() if v is not None})
    if args.no_muscles:
        data["muscles"] = False
    if args.no_contacts:
        data["contacts"] = False
    data = apply_overrides(data, args.set)
    return from_dict(ModelConfig, data, source=source, prefix="model")


def describe(model) -> str:
    """Human-readable table of bodies (masses), joints (ranges, deg) and actuators (limits)."""
    import math

    import mujoco
    import numpy as np

    m = model.mj_model
    name = lambda t, i: mujoco.mj_id2name(m, t, i)  # noqa: E731
    lines = [f"model {model.cfg.tier} / pelvis {model.cfg.pelvis}: "
             f"total mass {model.total_mass:.3f} kg, weight {model.body_weight:.1f} N, "
             f"dt {m.opt.timestep} s x {model.n_substeps} substeps"]
    if model.cfg.pelvis == "harness":
        lines.append(f"harness support {model.cfg.support_fraction:.0%} of body weight "
                     f"(pelvis gravcomp {m.body_gravcomp[1]:.3f})")
    lines.append("\nbodies:")
    for b in range(1, m.nbody):
        com = m.body_ipos[b]
        lines.append(f"  {name(mujoco.mjtObj.mjOBJ_BODY, b):10s} mass {m.body_mass[b]:8.4f} kg  "
                     f"COM ({com[0]:+.4f} {com[1]:+.4f} {com[2]:+.4f}) m  principal I "
                     f"({m.body_inertia[b][0]:.4f} {m.body_inertia[b][1]:.4f} {m.body_inertia[b][2]:.4f}) kg m^2")
    lines.append("\njoints:")
    for j in range(m.njnt):
        kind = "slide" if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else "hinge"
        dof = m.jnt_dofadr[j]
        rng = (f"range {math.degrees(m.jnt_range[j][0]):+7.1f} .. {math.degrees(m.jnt_range[j][1]):+7.1f} deg"
               if m.jnt_limited[j] and kind == "hinge" else "unlimited")
        lines.append(f"  {name(mujoco.mjtObj.mjOBJ_JOINT, j):12s} {kind}  {rng}  armature {m.dof_armature[dof]:.3f} "
                     f"damping {m.dof_damping[dof]:.2f} frictionloss {m.dof_frictionloss[dof]:.2f} "
                     f"stiffness {m.jnt_stiffness[j]:.0f}")
    lines.append("\nactuators:")
    for a in range(m.nu):
        target = m.actuator_trnid[a, 0]
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON:
            tgt = name(mujoco.mjtObj.mjOBJ_TENDON, target)
            f0 = m.actuator_gainprm[a, 2]
            lines.append(f"  {name(mujoco.mjtObj.mjOBJ_ACTUATOR, a):14s} muscle on {tgt}: F0 {f0:.0f} N, "
                         f"lengthrange {np.round(m.actuator_lengthrange[a], 4)}, unexcited (passive only)")
        else:
            tgt = name(mujoco.mjtObj.mjOBJ_JOINT, target)
            lo, hi = m.actuator_ctrlrange[a]
            flo, fhi = m.actuator_forcerange[a]
            lines.append(f"  {name(mujoco.mjtObj.mjOBJ_ACTUATOR, a):14s} motor on {tgt}: "
                         f"gear {m.actuator_gear[a, 0]:g}, ctrl {lo:+.1f} .. {hi:+.1f}, force {flo:+.1f} .. {fhi:+.1f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Build the model; write, describe and / or draw it."""
    import mujoco

    from exojax.sim.model import build_model

    cfg = config_from_args(args)
    model = build_model(cfg)
    if args.xml is None and not args.describe and args.figure is None:
        raise ConfigError("nothing to do: give --xml OUT.xml, --describe and / or --figure OUT.png")
    if args.describe:
        print(describe(model))
    if args.xml is not None:
        args.xml.parent.mkdir(parents=True, exist_ok=True)
        args.xml.write_text(model.xml)
        mujoco.MjModel.from_xml_path(str(args.xml))  # must compile on its own
        print(f"wrote {args.xml} ({model.mj_model.nq} qpos, {model.mj_model.nu} actuators, "
              f"{model.total_mass:.2f} kg)")
    if args.figure is not None:
        from exojax.sim.figure import draw_standing

        print(f"wrote {args.figure} ({draw_standing(args.figure, cfg)})")
    return 0
