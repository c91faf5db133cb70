"""`exojax render`: one tracked gait cycle of a run, with the desired pose drawn as a ghost.

    exojax render RUN [--stage 1|2] [--pattern NAME] [--scale S] [--controller policy|pd|...]
                      [--renderer auto|mujoco|stick] [--frames N] --out gait.mp4|gait.gif|strip.png [--force]

The episode is one of `exojax evaluate`'s, built the same way: RUN/config.toml's env, the
stage's patterns (Stage 2: the unseen set at its assigned stride times), the controller
(`controllers.env_config_for` + `make`, RUN/policy/ for `policy` and `mpc`) and the MJX rollout
(`rollout.run_specs`, which here also keeps the model's qpos). With a scale of the config's
`eval.scales` it is the protocol's repetition 0 of that pattern and scale: same user, same
reset noise, the same numbers as that row of `stage<n>_episodes.csv`; another scale runs a
one-scale protocol with the same seed.

Drawing, side view: MuJoCo's own renderer (`mujoco.Renderer`, the model's `side` camera)
where an OpenGL context can be made, tried with MUJOCO_GL = egl, then osmesa (or only the
user's MUJOCO_GL), in a child process: mujoco reads MUJOCO_GL when it is imported, and a
broken driver must not take the command down. Otherwise a matplotlib stick figure of the
sagittal legs (pelvis, hip, knee, ankle, heel, toe from the model's body positions). The
ghost is the desired pose: the goal angles of the tracked joints set on a copy of the step's
qpos, placed by `mujoco.mj_kinematics`. Output by suffix: `.mp4` (matplotlib's ffmpeg
writer: needs ffmpeg), `.gif` (Pillow), `.png` (a strip of `--frames` frames, always works).
Which renderer and writer were used is printed.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from exojax.config import ConfigError

HELP = "draw one tracked gait cycle of a run (desired pose as a ghost) as mp4, gif or a PNG strip"
KINDS = (".mp4", ".gif", ".png")
RENDERERS = ("auto", "mujoco", "stick")
GL_BACKENDS = ("egl", "osmesa")
FPS = 25
MAX_FRAMES = 60  # per cycle in a video: every k-th control step
SIZE = (640, 480)  # pixels (even: ffmpeg's H.264 needs even sizes)
GHOST_RGBA = (0.1, 0.75, 0.3, 0.45)


@dataclass(frozen=True)
class Cycle:
    """One rendered episode: the model's qpos and the desired-pose qpos per step, and its numbers."""

    model: Any  # exojax.sim.model.ExoModel
    qpos: np.ndarray  # (T + 1, nq), from the reset to the episode's end
    ghost_qpos: np.ndarray  # (T + 1, nq): qpos with the tracked joints at their goal angles
    angle_deg: np.ndarray  # (T + 1, J) tracked joints
    goal_deg: np.ndarray  # (T + 1, J)
    joints: tuple[str, ...]
    sides: tuple[str, ...]  # actuated sides, affected first
    dt: float  # control step, s
    episode: dict  # the protocol row (pattern, scale, baseline, ...) and the episode's metrics
    stage: int
    controller: str
    run_name: str  # the run config's name


def output_kind(out: Path) -> str:
    """`.mp4`, `.gif` or `.png` from the suffix of `out` (ValueError otherwise)."""
    kind = out.suffix.lower()
    if kind not in KINDS:
        raise ConfigError(f"--out {out}: the suffix must be one of {', '.join(KINDS)} (video, animation, image strip)")
    return kind


def check_writer(out: Path) -> str:
    """The writer for `out`'s suffix, or ValueError naming what is missing (before anything compiles)."""
    kind = output_kind(out)
    if kind == ".png":
        return "PNG strip (matplotlib)"
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import animation

    if kind == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise ConfigError(f"--out {out}: an .mp4 needs ffmpeg, which was not found (matplotlib runs "
                             f"{matplotlib.rcParams['animation.ffmpeg_path']!r}): install ffmpeg (e.g. "
                             "apt-get install ffmpeg) or write a .gif or .png instead")
        return "ffmpeg (matplotlib FFMpegWriter)"
    if not animation.PillowWriter.isAvailable():
        raise ConfigError(f"--out {out}: a .gif needs Pillow, which is not installed: pip install pillow, or write "
                         "a .png instead")
    return "Pillow (matplotlib PillowWriter)"


def ghost_qpos(model, qpos: np.ndarray, goal_deg: np.ndarray, sides: tuple[str, ...]) -> np.ndarray:
    """qpos (T, nq) with each tracked joint (hip, knee, ankle per side in `sides`) at its goal angle."""
    out = np.array(qpos, dtype=np.float64, copy=True)
    for k, side in enumerate(sides):
        out[:, model.qpos_joint[side]] = np.deg2rad(goal_deg[:, 3 * k:3 * k + 3])
    return out


def skeleton(model, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Sagittal (x forward, z up) points per qpos row: "pelvis" (T, 2), "trunk" (T, 2) (0.5 m up the
    pelvis axis), and per side (T, 5, 2): hip, knee, ankle, heel, toe. Forward kinematics
    (`mj_kinematics`) on a scratch MjData, so nothing else of the model state is touched."""
    import mujoco

    from exojax.sim.model import HEEL_POS, TOE_POS

    m = model.mj_model
    d = mujoco.MjData(m)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    pelvis = bid("pelvis")
    sides = ("r", "l")
    bodies = {s: [bid(f"thigh_{s}"), bid(f"shank_{s}"), bid(f"foot_{s}")] for s in sides}
    xz = lambda p: np.asarray(p)[[0, 2]]  # noqa: E731
    out: dict[str, list] = {"pelvis": [], "trunk": [], **{s: [] for s in sides}}
    for q in np.asarray(qpos, np.float64):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out["pelvis"].append(xz(d.xpos[pelvis]))
        out["trunk"].append(xz(d.xpos[pelvis] + 0.5 * d.xmat[pelvis].reshape(3, 3)[:, 2]))
        for s in sides:
            hip, knee, foot = (d.xpos[b] for b in bodies[s])
            r = d.xmat[bodies[s][2]].reshape(3, 3)
            out[s].append([xz(hip), xz(knee), xz(foot), xz(foot + r @ np.asarray(HEEL_POS)),
                           xz(foot + r @ np.asarray(TOE_POS))])
    return {k: np.asarray(v) for k, v in out.items()}


def _episode_index(prot, pattern: str, scale: float) -> int:
    for i, r in enumerate(prot.rows):
        if r["pattern"] == pattern and abs(float(r["scale"]) - scale) < 1e-9 and r["repetition"] == 0:
            return i
    raise ValueError(f"pattern {pattern!r} at scale {scale:g} is not in the protocol")  # pragma: no cover


def tracked_cycle(run_dir: str | Path, *, stage: int = 1, pattern: str | None = None, scale: float = 1.0,
                  controller: str = "policy", stream: TextIO | None = None) -> Cycle:
    """Roll out one episode of the run's Stage `stage` protocol (see the module doc) with qpos kept."""
    from exojax import gait
    from exojax.eval import controllers as C
    from exojax.eval.protocol import build_protocol
    from exojax.eval.rollout import run_specs, specs_of
    from exojax.eval.run import _load_run_config, default_timing, stage_env, stage_pattern_set
    from exojax.sim.model import build_model

    log = stream if stream is not None else sys.stderr
    run_dir = Path(run_dir)
    if stage not in (1, 2):
        raise ConfigError(f"--stage {stage}: must be 1 or 2")
    if not 0.0 < scale <= 2.0:
        raise ConfigError(f"--scale {scale:g}: must be in (0, 2] (1 = the pattern as recorded)")
    if controller not in C.NAMES:
        raise ConfigError(f"--controller {controller!r}: must be one of {', '.join(C.NAMES)}")
    cfg = _load_run_config(run_dir)
    policy_dir = run_dir / "policy"
    if controller in C.WITH_POLICY and not (policy_dir / "manifest.json").is_file():
        raise FileNotFoundError(f"{policy_dir}/manifest.json does not exist: export the run first (exojax export)")
    desired = gait.load_set(cfg.env.desired_set)
    baseline = gait.load_set(cfg.env.baseline_set)
    unseen = gait.load_set(cfg.eval.unseen_set) if stage == 2 else None
    pats = stage_pattern_set(stage, desired, unseen, None, default_timing(None, cfg.eval.unseen_set))
    names = list(pats.names)
    pattern = names[0] if pattern is None else pattern
    if pattern not in names:
        raise ConfigError(f"--pattern {pattern!r} is not a Stage {stage} pattern; choose one of {', '.join(names)}")
    # A scale of the protocol: exactly evaluate's episode; any other: a one-scale protocol, same seed.
    match = [s for s in cfg.eval.scales if abs(s - scale) < 1e-9]
    scales, reps = (tuple(cfg.eval.scales), cfg.eval.repetitions) if match else ((scale,), 1)
    scale = match[0] if match else scale
    u = cfg.env.user
    prot = build_protocol(stage, pats, baseline, seed=cfg.eval.seed, kp_range=u.kp_range, kd_range=u.kd_range,
                          torque_limit_range=u.torque_limit_range, scales=scales, repetitions=reps)
    i = _episode_index(prot, pattern, scale)
    env_config = C.env_config_for(controller, cfg.env)
    model = build_model(env_config.model)
    env, ctrl = stage_env(env_config, model, pats, baseline, controller,
                          policy_dir=policy_dir if controller in C.WITH_POLICY else None)
    one = lambda x: np.asarray(x)[[i]]  # noqa: E731
    import jax

    spec = jax.tree_util.tree_map(one, specs_of(prot))
    print("compiling the rollout (about a minute)", file=log, flush=True)
    res = run_specs(env, ctrl, spec, seed=cfg.eval.seed, key_index=np.asarray([i]), record_qpos=True)
    ok = np.isfinite(res.qpos[0]).all(1) & np.isfinite(res.angle_deg[0]).all(1)
    n = int(np.argmin(ok)) if not ok.all() else len(ok)  # the steps up to the episode's end (or a blow-up)
    qpos, goal = res.qpos[0, :n], res.goal_deg[0, :n]
    row = {**prot.rows[i], "episode_index": i, **{k: float(v[0]) for k, v in res.metrics.items()}}
    sides = tuple(env_config.actuated_sides)
    return Cycle(model=model, qpos=qpos, ghost_qpos=ghost_qpos(model, qpos, goal, sides),
                 angle_deg=res.angle_deg[0, :n], goal_deg=goal, joints=res.joint_names, sides=sides,
                 dt=float(env.dt), episode=row, stage=stage, controller=controller, run_name=cfg.name)


# --- mujoco.Renderer in a child process ------------------------------------------------------

def _gl_worker(inp: Path, out: Path) -> None:
    """Child process: render every qpos row (plus its ghost) with mujoco.Renderer into `out` (npz)."""
    import mujoco

    z = np.load(inp, allow_pickle=False)
    m = mujoco.MjModel.from_xml_string(str(z["xml"]))
    width, height = (int(v) for v in z["size"])
    ghost_bodies = set(int(b) for b in z["ghost_bodies"])
    d, dg = mujoco.MjData(m), mujoco.MjData(m)
    opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
    # A side view (looking along +y, like the model's `side` camera) closer in, fixed over the cycle.
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = z["lookat"]
    cam.distance, cam.azimuth, cam.elevation = 2.6, 90.0, -5.0
    renderer = mujoco.Renderer(m, height, width)
    frames = []
    try:
        for q, qg in zip(z["qpos"], z["ghost_qpos"]):
            d.qpos[:], dg.qpos[:] = q, qg
            mujoco.mj_forward(m, d)
            mujoco.mj_kinematics(m, dg)
            renderer.update_scene(d, camera=cam)
            scn = renderer.scene
            n0 = scn.ngeom
            mujoco.mjv_addGeoms(m, dg, opt, pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
            for g in range(n0, scn.ngeom):  # the ghost: the tracked leg only, translucent
                geom = scn.geoms[g]
                leg = geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and int(m.geom_bodyid[geom.objid]) in ghost_bodies
                geom.rgba[:] = GHOST_RGBA if leg else (0.0, 0.0, 0.0, 0.0)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    np.savez(out, frames=np.asarray(frames, np.uint8))


def mujoco_frames(cycle: Cycle, steps: np.ndarray, size: tuple[int, int] = SIZE,
                  timeout_s: float = 300.0) -> tuple[np.ndarray | None, str]:
    """(frames (N, H, W, 3) uint8, "MUJOCO_GL=<backend>") from mujoco.Renderer, or (None, why not).

    Tries the user's MUJOCO_GL if set, else each of GL_BACKENDS, each in a child process.
    """
    import mujoco

    m = cycle.model.mj_model
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    ghost = [bid(f"{b}_{s}") for s in cycle.sides for b in ("thigh", "shank", "foot")]
    pelvis = skeleton(cycle.model, cycle.qpos[steps])["pelvis"]
    lookat = np.array([pelvis[:, 0].mean(), 0.0, 0.6 * pelvis[:, 1].mean()])  # about the knees
    user = os.environ.get("MUJOCO_GL", "").strip()
    backends = (user,) if user else GL_BACKENDS
    failures = []
    with tempfile.TemporaryDirectory(prefix="exojax-render-") as tmp:
        inp, out = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(inp, xml=np.asarray(cycle.model.xml), qpos=cycle.qpos[steps], ghost_qpos=cycle.ghost_qpos[steps],
                 ghost_bodies=np.asarray(ghost, np.int32), size=np.asarray(size), lookat=lookat)
        for gl in backends:
            env = {**os.environ, "MUJOCO_GL": gl}
            if gl in GL_BACKENDS:  # PyOpenGL must load the same platform library as mujoco
                env["PYOPENGL_PLATFORM"] = gl
            cmd = [sys.executable, "-m", "exojax.eval.render", "--gl-worker", str(inp), str(out)]
            try:
                p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
            except subprocess.TimeoutExpired:
                failures.append(f"{gl}: no frames within {timeout_s:.0f} s")
                continue
            if p.returncode == 0 and out.is_file():
                return np.load(out)["frames"], f"MUJOCO_GL={gl}"
            lines = [ln.strip() for ln in p.stderr.splitlines() if ln.strip()]
            failures.append(f"{gl}: {lines[-1] if lines else f'exit status {p.returncode}'}")
    return None, "; ".join(failures)


# --- drawing ---------------------------------------------------------------------------------

def _errors_text(cycle: Cycle, t: int, short: bool = False) -> str:
    err = np.abs(cycle.angle_deg[t] - cycle.goal_deg[t])
    names = [j for j in cycle.joints if not j.endswith("_other")]  # the affected leg's
    vals = "/".join(f"{err[k]:.1f}" for k in range(len(names)))
    pct = 100.0 * t / max(len(cycle.qpos) - 1, 1)
    if short:
        return f"{pct:.0f} %: |error| {vals} deg"
    return f"{pct:3.0f} % gait cycle   |error| {'/'.join(names)} {vals} deg"


class StickFigure:
    """The sagittal stick figure of a cycle: `draw(ax, t)` draws step t (fixed limits over the cycle)."""

    def __init__(self, cycle: Cycle) -> None:
        self.cycle = cycle
        self.actual = skeleton(cycle.model, cycle.qpos)
        self.ghost = skeleton(cycle.model, cycle.ghost_qpos)
        pts = np.concatenate([self.actual[k].reshape(-1, 2) for k in ("pelvis", "trunk", "r", "l")]
                             + [self.ghost[s].reshape(-1, 2) for s in cycle.sides])
        lo, hi = pts.min(0), pts.max(0)
        pad = 0.1
        self.xlim = (lo[0] - pad, hi[0] + pad)
        self.ylim = (min(lo[1], 0.0) - 0.05, hi[1] + pad)

    def draw(self, ax, t: int) -> None:
        """Draw step `t` into `ax`: floor, trunk, both legs, the desired pose of the tracked legs."""
        c, a, g = self.cycle, self.actual, self.ghost
        ax.axhline(0.0, color="0.6", lw=2, zorder=0)
        ax.plot(*np.stack([a["pelvis"][t], a["trunk"][t]]).T, color="0.35", lw=5, solid_capstyle="round")
        for s in ("r", "l"):
            leg = a[s][t]
            main = s == c.sides[0]
            color = (0.15, 0.25, 0.6) if main else ((0.45, 0.5, 0.7) if s in c.sides else "0.6")
            path = np.stack([a["pelvis"][t], leg[0], leg[1], leg[2], leg[3], leg[4], leg[2]])
            ax.plot(*path.T, "-o", color=color, lw=3.5 if main else 2.5, ms=3.5, zorder=3 if main else 2,
                    label="tracked leg" if main else "other leg")
        for k, s in enumerate(c.sides):
            leg = g[s][t]
            path = np.stack([leg[0], leg[1], leg[2], leg[3], leg[4], leg[2]])
            ax.plot(*path.T, "--", color=GHOST_RGBA[:3], lw=2.2, zorder=4, label="desired pose" if k == 0 else None)
        ax.set_xlim(*self.xlim)
        ax.set_ylim(*self.ylim)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])


def _title(cycle: Cycle) -> str:
    e = cycle.episode
    return (f"{cycle.run_name}: {cycle.controller}, Stage {cycle.stage}, {e['pattern']} x{float(e['scale']):g} "
            f"(user {e['baseline']} x{float(e['baseline_scale']):g})")


def _drawer(cycle: Cycle, frames: np.ndarray | None, steps: np.ndarray):
    """draw(ax, k): frame k (step steps[k]) as a rendered image or as the stick figure."""
    stick = StickFigure(cycle) if frames is None else None

    def draw(ax, k: int) -> None:
        ax.clear()
        if stick is not None:
            stick.draw(ax, int(steps[k]))
        else:
            ax.imshow(frames[k])
            ax.set_axis_off()
        ax.set_title(_errors_text(cycle, int(steps[k])), fontsize=8)

    return draw


def video_steps(n_steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Every k-th step of a cycle of `n_steps` points (k so that at most `max_frames` remain)."""
    k = max(1, math.ceil(n_steps / max_frames))
    return np.arange(0, n_steps, k)


def strip_steps(n_steps: int, frames: int) -> np.ndarray:
    """`frames` steps evenly over the cycle, first and last included."""
    return np.unique(np.round(np.linspace(0, n_steps - 1, frames)).astype(int))


def write(cycle: Cycle, out: Path, *, renderer: str = "auto", frames: int = 8, stream: TextIO | None = None) -> dict:
    """Draw `cycle` to `out` (.mp4 / .gif / .png strip); returns what was used (renderer, writer, frames)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    log = stream if stream is not None else sys.stderr
    kind = output_kind(out)
    writer_name = check_writer(out)
    n = len(cycle.qpos)
    steps = strip_steps(n, frames) if kind == ".png" else video_steps(n)
    images, how = (None, "not tried (--renderer stick)")
    if renderer in ("auto", "mujoco"):
        images, how = mujoco_frames(cycle, steps)
        if images is None and renderer == "mujoco":
            raise ConfigError(f"--renderer mujoco: no OpenGL context for mujoco.Renderer ({how}); install EGL or "
                             "OSMesa (e.g. apt-get install libegl1 or libosmesa6), or use --renderer stick")
    used = f"mujoco.Renderer ({how})" if images is not None else f"matplotlib stick figure (mujoco.Renderer: {how})"
    print(f"render: {used}; writer: {writer_name}", file=log, flush=True)
    draw = _drawer(cycle, images, steps)
    title = _title(cycle)
    out.parent.mkdir(parents=True, exist_ok=True)
    w, h = SIZE
    if kind == ".png":
        fig, axes = plt.subplots(1, len(steps), figsize=(2.2 * len(steps), 3.4 if images is None else 2.4),
                                 squeeze=False)
        for k, ax in enumerate(axes[0]):
            draw(ax, k)
            ax.set_title(_errors_text(cycle, int(steps[k]), short=True), fontsize=7)
        if images is None:
            fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=7)
        ghost = "dashed green" if images is None else "green ghost"
        names = "/".join(j for j in cycle.joints if not j.endswith("_other"))
        fig.suptitle(f"{title}; {ghost}: desired pose; |error| {names}", fontsize=9)
        fig.tight_layout(rect=(0, 0.06 if images is None else 0, 1, 1))
        fig.savefig(out, dpi=110)
        plt.close(fig)
    else:
        fig, ax = plt.subplots(figsize=(w / 100, h / 100), dpi=100)
        fig.subplots_adjust(left=0.02, right=0.98 if images is not None else 0.75, bottom=0.02, top=0.88)
        fig.suptitle(title, fontsize=8)

        def update(k: int):
            draw(ax, k)
            if images is None:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
            return []

        anim = animation.FuncAnimation(fig, update, frames=len(steps), blit=False)
        writer = animation.FFMpegWriter(fps=FPS) if kind == ".mp4" else animation.PillowWriter(fps=FPS)
        anim.save(str(out), writer=writer, dpi=100)
        plt.close(fig)
    speed = (steps[1] - steps[0]) * cycle.dt * FPS if len(steps) > 1 else 1.0
    return {"out": str(out), "renderer": used, "writer": writer_name, "frames": int(len(steps)),
            "steps": steps.tolist(), "playback_speed": float(speed) if kind != ".png" else None}


def render_run(run_dir: str | Path, out: str | Path, *, stage: int = 1, pattern: str | None = None,
               scale: float = 1.0, controller: str = "policy", renderer: str = "auto", frames: int = 8,
               force: bool = False, stream: TextIO | None = None) -> dict:
    """Roll out and draw one gait cycle of the run in `run_dir` to `out`; returns what was written.

    Every check that can fail (output suffix and writer, an existing `out` without `force`,
    the run folder, the pattern) runs before the rollout compiles.
    """
    out = Path(out)
    if renderer not in RENDERERS:
        raise ConfigError(f"--renderer {renderer!r}: must be one of {', '.join(RENDERERS)}")
    if not 1 <= frames <= 32:
        raise ConfigError(f"--frames {frames}: must be in 1..32")
    check_writer(out)
    if out.is_dir():
        raise FileExistsError(f"--out {out} is a folder; give a file name ending in {', '.join(KINDS)}")
    if out.exists() and not force:
        raise FileExistsError(f"--out {out} exists: pass --force to replace it (nothing was written)")
    cycle = tracked_cycle(run_dir, stage=stage, pattern=pattern, scale=scale, controller=controller, stream=stream)
    info = write(cycle, out, renderer=renderer, frames=frames, stream=stream)
    e = cycle.episode
    info["episode"] = e
    info["mae_deg"] = {j: e[f"mae_{j}_deg"] for j in cycle.joints}
    return info


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `exojax render`."""
    parser.add_argument("run_dir", type=Path, help="training run folder (config.toml, policy/)")
    parser.add_argument("--out", type=Path, required=True, help="gait.mp4 (needs ffmpeg), gait.gif or strip.png")
    parser.add_argument("--stage", type=int, choices=(1, 2), default=1,
                        help="protocol stage: 1 = the desired speed classes' mean patterns, 2 = unseen (default 1)")
    parser.add_argument("--pattern", default=None, help="pattern name of that stage (default: its first)")
    parser.add_argument("--scale", type=float, default=1.0, help="desired scale factor (default 1)")
    # The names of exojax.eval.controllers.NAMES, written out: importing it pulls in jax, and --help stays fast.
    parser.add_argument("--controller", choices=("policy", "pd", "computed-torque", "oracle", "mpc", "zero"),
                        default="policy", help="controller (default: policy; mpc: sampling MPC around RUN's policy)")
    parser.add_argument("--renderer", choices=RENDERERS, default="auto",
                        help="mujoco (OpenGL: EGL or OSMesa), stick (matplotlib), auto = mujoco where it works")
    parser.add_argument("--frames", type=int, default=8, help="frames of a .png strip (default 8)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


def run(args: argparse.Namespace) -> int:
    """Render, then print the file, the episode and its MAE."""
    info = render_run(args.run_dir, args.out, stage=args.stage, pattern=args.pattern, scale=args.scale,
                      controller=args.controller, renderer=args.renderer, frames=args.frames, force=args.force)
    e = info["episode"]
    mae = " / ".join(f"{v:.2f}" for v in info["mae_deg"].values())
    speed = f", {info['playback_speed']:.2g}x real time" if info["playback_speed"] else ""
    print(f"wrote {info['out']} ({info['frames']} frames{speed}): Stage {args.stage} episode {e['episode_index']} "
          f"({e['pattern']} x{float(e['scale']):g}, user {e['baseline']} x{float(e['baseline_scale']):g}); "
          f"MAE {' / '.join(info['mae_deg'])} {mae} deg")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--gl-worker":
        _gl_worker(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit("usage: exojax render ... (this module's entry point is the GL worker of `exojax render`)")
