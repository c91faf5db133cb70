"""`exojax evaluate --stage robust`: Stage 1 patterns under a grid of plant, sensor and user conditions.

The grid varies one kind of condition at a time (`CONDITIONS`) at several levels, everything
else nominal: observation latency and control delay (ms), Gaussian noise on the observed
angles (deg) and velocities (deg/s), segment masses and inertias, hinge friction (damping and
friction loss together), rotor inertia (armature), foot-floor friction, exo torque (command ->
applied), the user's strength (PD gains and torque limit), spasticity (N m s / rad beyond
`env.user.spasticity_threshold`) and random torque pulses (peak N m, at `env.user`'s rate and
duration). Episodes: the Stage 1 patterns (the mean of every speed class) x desired scales
`SCALES` x `REPETITIONS`, with the seeded users of the Stage 1 protocol (`build_protocol`);
every condition runs the very same episodes from the same start states, so levels differ by
the condition alone. The nominal episodes run once and stand for the nominal level of every
condition.

Every level lives in the episode spec (`EpisodeSpec.rand`, `exojax.sim.randomize`), so the
whole grid is one env configuration (`env.randomize` spanning the grid) and one compiled
program. Model-based controllers keep the nominal model; the physics-rate impedance driver reads
its encoders undelayed (so latency and noise reach only the policy's observation).

Output (beside a stage evaluation, in the same `<controller>` folder; its own settings file):
`robust_overall.csv` (condition, level, joint, mae_deg_mean, mae_deg_sd, episodes, failures),
`robust_safety.csv` (condition, level + `tables.safety`), `robust_episodes.csv`, `robust.md`,
`robust.png` (MAE against level, one panel per condition) and `robust_settings.json`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from exojax.config import ConfigError
from exojax.eval import tables
from exojax.gait import JOINTS

SCALES = (0.6, 0.9, 1.2)
REPETITIONS = 1
SETTINGS = "robust_settings.json"
PREFIX = "robust"  # what a robust evaluation writes: robust* (its settings file included), beside any stage files
COMPARED = ("controller", "engine", "seed", "scales", "repetitions", "conditions", "patterns")


@dataclass(frozen=True)
class Condition:
    """One kind of condition: its levels (the nominal one among them) and the spec fields it sets."""

    name: str
    unit: str
    levels: tuple[float, ...]
    nominal: float


CONDITIONS = (
    Condition("obs_latency", "ms", (0.0, 10.0, 20.0, 40.0), 0.0),
    Condition("control_delay", "ms", (0.0, 10.0, 20.0, 40.0), 0.0),
    Condition("angle_noise", "deg SD", (0.0, 0.5, 1.0, 2.0), 0.0),
    Condition("velocity_noise", "deg/s SD", (0.0, 5.0, 10.0, 20.0), 0.0),
    Condition("mass_scale", "x", (0.8, 1.0, 1.2), 1.0),
    Condition("joint_friction_scale", "x", (0.5, 1.0, 2.0), 1.0),
    Condition("armature_scale", "x", (0.5, 1.0, 2.0), 1.0),
    Condition("floor_friction_scale", "x", (0.5, 1.0, 1.5), 1.0),
    Condition("torque_scale", "x", (0.8, 0.9, 1.0, 1.1, 1.2), 1.0),
    Condition("user_strength", "x", (1.0, 1.5, 2.0), 1.0),
    Condition("spasticity_gain", "N m s/rad", (0.0, 5.0, 10.0, 20.0), 0.0),
    Condition("perturbation_torque", "N m", (0.0, 10.0, 20.0, 40.0), 0.0),
)
NOMINAL = "nominal"


def _steps(ms: float, control_dt: float, name: str) -> int:
    k = ms / 1000.0 / control_dt
    if abs(k - round(k)) > 1e-6:
        raise ConfigError(f"robust condition {name} = {ms:g} ms is not a whole multiple of env.model.control_dt = "
                          f"{control_dt} s")
    return int(round(k))


def level_randomization(rand: Any, condition: Condition, level: float, control_dt: float) -> Any:
    """`rand` (a nominal numpy Randomization) with `condition` set to `level`."""
    ones = lambda x: np.full_like(x, level)  # noqa: E731
    name = condition.name
    if name == "obs_latency":
        return rand.replace(obs_delay=np.int32(_steps(level, control_dt, name)))
    if name == "control_delay":
        return rand.replace(action_delay=np.int32(_steps(level, control_dt, name)))
    if name == "angle_noise":
        return rand.replace(angle_noise=np.float32(np.deg2rad(level)))
    if name == "velocity_noise":
        return rand.replace(velocity_noise=np.float32(np.deg2rad(level)))
    if name == "mass_scale":
        return rand.replace(mass_scale=ones(rand.mass_scale))
    if name == "joint_friction_scale":
        return rand.replace(damping_scale=ones(rand.damping_scale), frictionloss_scale=ones(rand.frictionloss_scale))
    if name == "armature_scale":
        return rand.replace(armature_scale=ones(rand.armature_scale))
    if name == "floor_friction_scale":
        return rand.replace(floor_friction_scale=np.float32(level))
    if name == "torque_scale":
        return rand.replace(torque_scale=ones(rand.torque_scale))
    if name == "user_strength":
        return rand.replace(user_gain_scale=np.float32(level), user_torque_scale=np.float32(level))
    if name == "spasticity_gain":
        return rand.replace(spasticity_gain=np.float32(level))
    if name == "perturbation_torque":
        return rand.replace(perturbation_torque=np.float32(level))
    raise ValueError(f"unknown robust condition {name!r}")


def grid_config(env_config: Any, conditions: tuple[Condition, ...] = CONDITIONS) -> Any:
    """The env configuration of the whole grid: `env.randomize` spanning every level (the delay
    lines long enough for the longest delay); the episodes' own values come with their specs."""
    from exojax.sim.env_config import RandomizeConfig

    span = {c.name: (min(c.levels), max(c.levels)) for c in conditions}
    get = lambda name, default, f=1.0: tuple(f * x for x in span.get(name, default))  # noqa: E731
    rand = RandomizeConfig(
        mass_scale_range=get("mass_scale", (1.0, 1.0)),
        damping_scale_range=get("joint_friction_scale", (1.0, 1.0)),
        frictionloss_scale_range=get("joint_friction_scale", (1.0, 1.0)),
        armature_scale_range=get("armature_scale", (1.0, 1.0)),
        floor_friction_scale_range=get("floor_friction_scale", (1.0, 1.0)),
        torque_scale_range=get("torque_scale", (1.0, 1.0)),
        obs_latency_range=get("obs_latency", (0.0, 0.0), 1e-3),
        control_delay_range=get("control_delay", (0.0, 0.0), 1e-3),
        angle_noise_deg_range=get("angle_noise", (0.0, 0.0)),
        velocity_noise_deg_s_range=get("velocity_noise", (0.0, 0.0)),
        user_gain_scale_range=get("user_strength", (1.0, 1.0)),
        user_torque_scale_range=get("user_strength", (1.0, 1.0)),
    )
    try:
        return dataclasses.replace(env_config, randomize=rand)
    except ValueError as err:
        raise ConfigError(f"the robust grid does not fit this env: {err}") from None


@dataclass(frozen=True)
class Block:
    """Episodes of one set of conditions: the nominal one, or one condition at one level."""

    condition: str
    level: float
    rand: Any  # numpy Randomization shared by the block's episodes


def blocks(env, conditions: tuple[Condition, ...] = CONDITIONS) -> tuple[list[Block], dict[tuple[str, float], int]]:
    """The distinct blocks to run and, per (condition, level), the index of the block that holds it
    (every nominal level points at the one nominal block)."""
    from exojax.sim import randomize as R

    nominal = R.nominal(env.config, *R.sizes(env.mj_model, env.config), np)
    out, where = [Block(NOMINAL, 0.0, nominal)], {}
    for c in conditions:
        for level in c.levels:
            rand = level_randomization(nominal, c, level, env.control_dt)
            same = all(np.array_equal(a, b) for a, b in zip(_leaves(rand), _leaves(nominal)))
            if same:
                where[(c.name, level)] = 0
            else:
                where[(c.name, level)] = len(out)
                out.append(Block(c.name, level, rand))
    return out, where


def _leaves(tree: Any) -> list[np.ndarray]:
    import jax

    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def block_specs(base: Any, block_list: list[Block]) -> Any:
    """The protocol's specs (`base`, E episodes) repeated once per block, each block with its draws."""
    import jax

    n = int(np.shape(base.desired_index)[0])
    parts = []
    for b in block_list:
        rand = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)).copy(), b.rand)
        parts.append(base.replace(rand=rand))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)


def check_output(out_dir: Path, settings: dict[str, Any], *, force: bool = False) -> list[Path]:
    """Refuse (`run.EvalFolderError`) a folder whose robust_* files come from other settings, unless
    `force`; returns the earlier robust_* files to replace. Stage files beside them are left alone."""
    from exojax.eval.run import EvalFolderError, settings_diff

    if out_dir.exists() and not out_dir.is_dir():
        raise EvalFolderError(f"{out_dir} exists and is not a folder")
    old = sorted(f for f in out_dir.iterdir() if f.is_file() and f.name.startswith(PREFIX)) if out_dir.is_dir() else []
    if force or not old:
        return old
    hint = "pass --force to replace it, or --out another folder"
    try:
        before = json.loads((out_dir / SETTINGS).read_text())
    except (OSError, ValueError):
        raise EvalFolderError(f"{out_dir} holds robust results without a readable {SETTINGS}; refusing to mix "
                              f"results: {hint}") from None
    diff = settings_diff(before, settings, keys=COMPARED)
    if diff:
        raise EvalFolderError(f"{out_dir} already holds a robustness evaluation with other settings "
                              f"({'; '.join(diff)}); refusing to overwrite it: {hint}")
    return old


def summary_rows(episodes: list[dict], where: dict[tuple[str, float], int], block_list: list[Block],
                 conditions: tuple[Condition, ...], n: int) -> tuple[list[dict], list[dict]]:
    """(robust_overall rows, robust_safety rows): per condition and level, the block's episodes."""
    overall, safety = [], []
    for c in conditions:
        for level in c.levels:
            b = where[(c.name, level)]
            members = episodes[b * n:(b + 1) * n]
            fails = int(sum(e["failure"] for e in members))
            for r in tables.overall(members):
                overall.append({"condition": c.name, "level": level, **r, "failures": fails})
            for r in tables.safety(members):
                safety.append({"condition": c.name, "level": level, **r})
    return overall, safety


def evaluate_robust(env_config: Any, out_dir: str | Path, *, controller: str = "pd", engine: str = "mjx",
                    seed: int = 0, scales: tuple[float, ...] | None = None, repetitions: int = REPETITIONS,
                    conditions: tuple[Condition, ...] | None = None, policy_dir: str | Path | None = None,
                    batch_size: int = 200, header: dict | None = None, force: bool = False,
                    stream: TextIO | None = None) -> dict:
    """Run `controller` on the robustness grid for `env_config`; write the robust_* files to `out_dir`.

    `scales` and `conditions` default to `SCALES` and `CONDITIONS`.
    """
    from exojax import gait
    from exojax.eval import controllers as C
    from exojax.eval import figures
    from exojax.eval.protocol import build_protocol, stage_patterns
    from exojax.eval.rollout import run_specs, specs_of
    from exojax.eval.run import BatchProgress
    from exojax.sim.env import ExoGaitEnv

    log = stream if stream is not None else sys.stderr
    scales = SCALES if scales is None else tuple(scales)
    conditions = CONDITIONS if conditions is None else tuple(conditions)
    if engine != "mjx":
        raise ConfigError(f"--stage robust runs on --engine mjx only (got {engine!r}): the grid is one batched program")
    if controller not in C.NAMES:
        raise ConfigError(f"controller {controller!r}: must be one of {', '.join(C.NAMES)}")
    if repetitions < 1 or not scales:
        raise ConfigError(f"repetitions {repetitions} and scales {scales}: need at least one of each")
    desired = gait.load_set(env_config.desired_set)
    baseline = gait.load_set(env_config.baseline_set)
    cfg = grid_config(C.env_config_for(controller, env_config), conditions)
    out_dir = Path(out_dir)
    settings = {"controller": controller, "engine": engine, "drive": cfg.drive, "seed": seed,
                "patterns": "dataset sets", **(header or {}), "scales": list(scales), "repetitions": repetitions,
                "conditions": {c.name: {"unit": c.unit, "levels": list(c.levels)} for c in conditions}}
    stale = check_output(out_dir, settings, force=force)
    for f in stale:
        f.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / SETTINGS).write_text(json.dumps(settings, indent=2) + "\n")

    pats = stage_patterns(1, desired)
    u = cfg.user
    prot = build_protocol(1, pats, baseline, seed=seed, kp_range=u.kp_range, kd_range=u.kd_range,
                          torque_limit_range=u.torque_limit_range, scales=tuple(scales), repetitions=repetitions)
    env = ExoGaitEnv(cfg, desired=pats, baseline=baseline)
    block_list, where = blocks(env, conditions)
    n = len(prot)
    specs = block_specs(specs_of(prot), block_list)
    print(f"robustness grid: {len(block_list)} blocks x {n} episodes; compiling the evaluation (about a minute)",
          file=log, flush=True)
    progress = BatchProgress(n * len(block_list), "robust", log)
    t0 = time.perf_counter()
    try:
        ctrl = C.make(controller, env, policy_dir=policy_dir)
        # Every block starts episode i from the same state: key index i.
        result = run_specs(env, ctrl, specs, seed=seed, batch_size=batch_size,
                           key_index=np.tile(np.arange(n), len(block_list)), progress=progress)
    finally:
        progress.close()
    wall = time.perf_counter() - t0

    rows = []
    for b in block_list:
        for i, r in enumerate(prot.rows):
            rows.append({"condition": b.condition, "level": b.level, **r, "kp": float(prot.kp[i]),
                         "kd": float(prot.kd[i]), "user_torque_limit": float(prot.user_torque_limit[i])})
    episodes = result.episode_rows(rows)
    tables.write_csv(out_dir / "robust_episodes.csv", episodes)
    overall, safety = summary_rows(episodes, where, block_list, conditions, n)
    tables.write_csv(out_dir / "robust_overall.csv", overall)
    tables.write_csv(out_dir / "robust_safety.csv", safety)
    fig = figures.robust(overall, {c.name: c.unit for c in conditions}, out_dir / "robust.png",
                         title=f"Robustness: Stage 1 patterns ({controller}), MAE mean ± SD over episodes")
    head = {k: settings[k] for k in ("controller", "engine", "drive", "seed", *(header or {}))}
    md = [f"# Robustness grid: controller `{controller}`, engine `{engine}`", ""]
    md += [f"- {k}: {v}" for k, v in head.items()]
    md += [f"- episodes per level: {n} (Stage 1 patterns x scales {', '.join(f'{s:g}' for s in scales)} x "
           f"{repetitions} repetition(s)); {len(block_list)} distinct blocks, {len(episodes)} episodes",
           f"- wall_s (incl. compile): {wall:.0f}", "",
           "One condition at a time, everything else nominal; MAE = mean absolute tracking error of one "
           "episode (degrees), mean ± SD over episodes.", ""]
    for c in conditions:
        mine = [r for r in overall if r["condition"] == c.name]
        table = []
        for level in c.levels:
            at = {r["joint"]: r for r in mine if r["level"] == level}
            row = {f"{c.name} ({c.unit})": f"{level:g}"}
            row.update({j: f"{at[j]['mae_deg_mean']:.2f} ± {at[j]['mae_deg_sd']:.2f}" for j in JOINTS})
            row["failures"] = at[JOINTS[0]]["failures"]
            table.append(row)
        md.append(tables.markdown(table, f"{c.name} ({c.unit})"))
    md += ["## Figure", "", f"![robust]({fig.name})", "",
           "Safety and interaction per condition and level: `robust_safety.csv`.", ""]
    (out_dir / "robust.md").write_text("\n".join(md) + "\n")
    return {"out_dir": str(out_dir), "overall": overall, "episodes": len(episodes), "wall_s": wall,
            "markdown": str(out_dir / "robust.md")}


def evaluate_robust_run(run_dir: str | Path, *, controller: str = "policy", engine: str = "mjx",
                        seed: int | None = None, repetitions: int | None = None, force: bool = False,
                        out: str | Path | None = None) -> dict:
    """The robustness grid of a run folder: writes DIR/eval/<controller>/robust_* (`out` replaces DIR/eval)."""
    from exojax.eval.run import _load_run_config, output_name

    run_dir = Path(run_dir)
    cfg = _load_run_config(run_dir)
    policy_dir = run_dir / "policy"
    if controller == "policy" and not (policy_dir / "manifest.json").is_file():
        raise FileNotFoundError(f"{policy_dir}/manifest.json does not exist: export the run first (exojax export)")
    folder = (run_dir / "eval" if out is None else Path(out)) / output_name(controller, engine)
    return evaluate_robust(cfg.env, folder, controller=controller, engine=engine,
                           seed=cfg.eval.seed if seed is None else seed,
                           repetitions=REPETITIONS if repetitions is None else repetitions,
                           policy_dir=policy_dir if controller == "policy" else None,
                           header={"run": str(run_dir)}, force=force)


def format_summary(summary: dict) -> str:
    """The grid's MAE per condition and level (mean, deg), one line each, and where the Markdown is."""
    lines = ["condition level: hip / knee / ankle MAE (deg, mean over episodes) [failures]"]
    seen: dict[tuple[str, float], dict[str, Any]] = {}
    for r in summary["overall"]:
        seen.setdefault((r["condition"], r["level"]), {})[r["joint"]] = r
    for (cond, level), at in seen.items():
        mae = " / ".join(f"{at[j]['mae_deg_mean']:.2f}" for j in JOINTS)
        lines.append(f"  {cond} {level:g}: {mae} [{at[JOINTS[0]]['failures']}]")
    lines.append(f"robust: {summary['markdown']} ({summary['wall_s']:.0f} s)")
    return "\n".join(lines)
