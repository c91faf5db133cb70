"""A picture of the model: MuJoCo's renderer where OpenGL works, else a matplotlib stick figure.

`exojax model --figure OUT.png` settles the model for 1 s (all controls zero) and draws it
from the side (docs/model_standing.png is the default model in the harness).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from exojax.sim.model import ModelConfig, build_model


def _settled(cfg: ModelConfig, seconds: float = 1.0):
    model = build_model(cfg)
    d = mujoco.MjData(model.mj_model)
    for _ in range(int(seconds / model.mj_model.opt.timestep)):
        mujoco.mj_step(model.mj_model, d)
    return model, d


def _try_renderer(model, d) -> np.ndarray | None:
    try:
        r = mujoco.Renderer(model.mj_model, 480, 640)
        r.update_scene(d, camera="side")
        return r.render()
    except Exception:  # no EGL / OSMesa / GLFW context on this machine
        return None


def stick_figure(model, d, path: Path) -> None:
    """Side view (x forward, z up) of segment axes, exo uprights, contact spheres and floor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from exojax.sim.model import foot_vertical_force_native

    m = model.mj_model
    fig, ax = plt.subplots(figsize=(5, 7))
    ax.axhline(0, color="0.5", lw=3)
    name = lambda t, i: mujoco.mj_id2name(m, t, i)  # noqa: E731
    for g in range(m.ngeom):
        gname = name(mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            c, R, half = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g, 1]
            a, b = c - R[:, 2] * half, c + R[:, 2] * half
            exo = gname.startswith("exo")
            left = gname.endswith("_l_geom")
            if abs(R[1, 2]) > 0.9:  # capsule across the body (pelvis, waist belt): a disc side-on
                ax.add_patch(plt.Circle((c[0], c[2]), m.geom_size[g, 0], zorder=3 if exo else 1,
                                        color=(0.2, 0.3, 0.6) if exo else (0.85, 0.65, 0.5), alpha=0.8))
                continue
            width = 2.5 if exo else max(3.0, 90 * m.geom_size[g, 0])
            color = (0.2, 0.3, 0.6) if exo else ((0.75, 0.6, 0.5) if left else (0.85, 0.65, 0.5))
            ax.plot([a[0], b[0]], [a[2], b[2]], lw=width, color=color, solid_capstyle="round",
                    alpha=0.6 if left else 1.0, zorder=3 if exo else 2)
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            p = d.geom_xpos[g]
            ax.add_patch(plt.Circle((p[0], p[2]), m.geom_size[g, 0], color="k", zorder=4))
    for b in range(1, m.nbody):
        ax.plot(*d.xipos[b][[0, 2]], "o", ms=4, mfc="w", mec="r", zorder=5)
    grf = foot_vertical_force_native(model, d)
    cfg = model.cfg
    support = f"harness {cfg.support_fraction:.0%} BWS" if cfg.pelvis == "harness" else "pelvis fixed"
    ax.set_title(f"exojax sagittal model, {support}, zero controls\n"
                 f"{model.total_mass:.1f} kg; floor carries {grf.sum():.0f} N "
                 f"(r {grf[0]:.0f} / l {grf[1]:.0f}) = {grf.sum() / model.body_weight:.0%} BW", fontsize=9)
    ax.text(0.02, 0.97, "red o: segment COMs; blue: exo uprights; black: heel/toe contact spheres",
            transform=ax.transAxes, fontsize=7, va="top")
    ax.set_aspect("equal")
    ax.set_xlim(-0.6, 0.6)
    ax.set_ylim(-0.05, 1.85)
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("z up (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def draw_standing(path: Path, cfg: ModelConfig | None = None) -> str:
    """Write the standing picture of `cfg` (default: the default model) to `path`; returns which method drew it."""
    model, d = _settled(cfg if cfg is not None else ModelConfig())
    img = _try_renderer(model, d)
    path.parent.mkdir(parents=True, exist_ok=True)
    if img is not None:
        import matplotlib.pyplot as plt

        plt.imsave(path, img)
        return "mujoco.Renderer"
    stick_figure(model, d, path)
    return "matplotlib stick figure"
