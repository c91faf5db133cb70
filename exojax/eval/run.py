"""Evaluate a controller on the paper's Stage 1 / Stage 2 protocol and write tables and figures.

`evaluate_run(DIR, ...)` evaluates a training run folder (DIR/config.toml, DIR/policy/);
`evaluate(env_config, out_dir, ...)` runs any controller on an EnvConfig without a run
(the PD / computed-torque / zero baselines). Output folder (under DIR/eval/ for a run):
`<controller>[-mujoco][-<patterns folder name>]/`, suffixes only when given, with

- `stage{n}_overall.csv` (joint, mae_deg_mean, mae_deg_sd, episodes; rows hip, knee, ankle),
- `stage{n}_by_speed.csv`, `_by_subject.csv` (baseline subject), `_by_scale.csv` (desired
  scale), `_by_baseline_scale.csv`: the same statistics per group,
- `stage{n}_episodes.csv`: one row per episode (spec, MAE per joint, return, failure,
  interaction metrics), `stage{n}.md`: every table in degrees, and PNG figures
  (`stage{n}_tracking.png`, `stage{n}_box_{speed,subject,scale,baseline_scale}.png`,
  `training_reward.png` when DIR/metrics.csv exists).

Patterns: Stage 1 runs the mean pattern of every speed class of the desired set; Stage 2 the
unseen set, each pattern assigned to a speed class (`exojax.eval.protocol`). `patterns`
(a folder in the dataset format) replaces the unseen set in Stage 2; in Stage 1 it replaces
the desired set: its `mean` pattern per speed class, or, when it has none, every pattern at
its own stride time. Episodes with a physics failure stay in the tables (their MAE is over
the steps before the failure) and are counted in the Markdown.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from exojax.eval import tables
from exojax.eval.protocol import REPETITIONS, SCALES, build_protocol, stage_patterns

GROUPS = (
    ("by_speed", "speed_class", "speed class"),
    ("by_subject", "baseline_subject", "baseline subject"),
    ("by_scale", "scale", "desired scale"),
    ("by_baseline_scale", "baseline_scale", "baseline scale"),
)
STAGE_TITLES = {1: "Stage 1 (seen patterns)", 2: "Stage 2 (unseen patterns)"}
ENGINES = ("mjx", "mujoco")


def output_name(controller: str, engine: str = "mjx", patterns: str | Path | None = None) -> str:
    """`<controller>[-mujoco][-<patterns folder name>]`: every variant gets its own folder."""
    name = controller
    if engine == "mujoco":
        name += "-mujoco"
    if patterns is not None:
        name += f"-{Path(patterns).resolve().name}"
    return name


def stage_pattern_set(stage: int, desired, unseen, override=None):
    """The desired patterns of `stage`, with a user's folder `override` (a PatternSet) if given."""
    from exojax.gait import PatternSet

    if stage == 2:
        return stage_patterns(2, desired, override if override is not None else unseen)
    if override is None:
        return stage_patterns(1, desired)
    if any(p.statistic == "mean" for p in override):
        return stage_patterns(1, override)
    return PatternSet(tuple(override), override.folder, override.set)


def _episode_rows(protocol, result) -> list[dict]:
    rows = []
    for i, r in enumerate(protocol.rows):
        rows.append({**r, "kp": float(protocol.kp[i]), "kd": float(protocol.kd[i]),
                     "user_torque_limit": float(protocol.user_torque_limit[i])})
    return result.episode_rows(rows)


def _interaction_table(episodes: list[dict], joints: tuple[str, ...]) -> list[dict]:
    mean = lambda k: float(np.mean([e[k] for e in episodes]))  # noqa: E731
    out = []
    for j in joints:
        row = {"joint": j, "exo_abs_torque_nm": mean(f"exo_torque_{j}_mean_abs"),
               "exo_abs_work_j": mean(f"exo_abs_work_{j}_j"), "exo_net_work_j": mean(f"exo_work_{j}_j")}
        if not j.endswith("_other"):
            row.update(user_abs_torque_nm=mean(f"user_torque_{j}_mean_abs"),
                       user_abs_work_j=mean(f"user_abs_work_{j}_j"), user_net_work_j=mean(f"user_work_{j}_j"))
        out.append(row)
    return out


def write_stage(out_dir: Path, stage: int, protocol, result, *, header: dict[str, Any],
                metrics_csv: Path | None = None) -> dict:
    """Write the CSV / Markdown tables and figures of one stage; returns its summary."""
    from exojax.eval import figures

    out_dir.mkdir(parents=True, exist_ok=True)
    p = f"stage{stage}"
    episodes = _episode_rows(protocol, result)
    tables.write_csv(out_dir / f"{p}_episodes.csv", episodes)
    overall = tables.overall(episodes)
    tables.write_csv(out_dir / f"{p}_overall.csv", overall)
    md = [f"# {STAGE_TITLES[stage]}: controller `{header['controller']}`, engine `{header['engine']}`", ""]
    md += [f"- {k}: {v}" for k, v in header.items()]
    fails = int(sum(e["failure"] for e in episodes))
    md += [f"- episodes: {len(episodes)}, physics failures: {fails}", "",
           "MAE = mean absolute tracking error of one episode (degrees); mean ± SD over episodes.", ""]
    md.append(tables.markdown(overall, "Overall MAE (deg)"))
    for suffix, key, label in GROUPS:
        rows = tables.grouped(episodes, key)
        tables.write_csv(out_dir / f"{p}_{suffix}.csv", rows)
        md.append(tables.markdown(tables.pivot_by_joint(rows, key), f"MAE by {label} (deg, mean ± SD)"))
    md.append(tables.markdown(_interaction_table(episodes, result.joint_names),
                              "Interaction (means over episodes: |torque| per step in N m, work per episode in J)"))
    share = float(np.mean([e["exo_share"] for e in episodes]))
    md += [f"Exo share of the affected leg's joint torque, sum|exo| / (sum|exo| + sum|user|): {share:.2f}", ""]
    figs = [figures.tracking(protocol.rows, result.angle_deg, result.goal_deg, out_dir / f"{p}_tracking.png",
                             title=f"{STAGE_TITLES[stage]}: desired vs tracked ({header['controller']})")]
    for suffix, key, label in GROUPS:
        figs.append(figures.boxplot(episodes, key, out_dir / f"{p}_box_{suffix[3:]}.png",
                                    title=f"{STAGE_TITLES[stage]}: MAE per {label}", xlabel=label))
    if metrics_csv is not None:
        fig = figures.training_reward(metrics_csv, out_dir / "training_reward.png")
        if fig is not None:
            figs.append(fig)
    md += ["## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figs]
    (out_dir / f"{p}.md").write_text("\n".join(md) + "\n")
    return {"overall": overall, "episodes": len(episodes), "failures": fails,
            "files": sorted(str(f.name) for f in out_dir.glob(f"{p}*"))}


def evaluate(env_config, out_dir: str | Path, *, stages=(1, 2), controller: str = "pd", engine: str = "mjx",
             patterns: str | Path | None = None, seed: int = 0, scales=SCALES, repetitions: int = REPETITIONS,
             unseen_set: str = "unseen", policy_dir: str | Path | None = None, metrics_csv: Path | None = None,
             batch_size: int = 200, header: dict | None = None) -> dict:
    """Run `controller` on the protocol's `stages` for `env_config`; write everything to `out_dir`."""
    from exojax import gait
    from exojax.eval import controllers as C

    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r}: must be one of {', '.join(ENGINES)}")
    if controller not in C.NAMES:
        raise ValueError(f"controller {controller!r}: must be one of {', '.join(C.NAMES)}")
    stages = tuple(int(s) for s in stages)
    if not stages or any(s not in (1, 2) for s in stages):
        raise ValueError(f"stages {stages}: must be 1, 2 or both")
    # Load every pattern set first: a malformed folder stops before any compile.
    override = gait.load_set(patterns) if patterns is not None else None
    desired = gait.load_set(env_config.desired_set)
    baseline = gait.load_set(env_config.baseline_set)
    unseen = gait.load_set(unseen_set) if 2 in stages and override is None else None
    from exojax.sim.model import build_model

    model = build_model(env_config.model)
    env_config = C.env_config_for(controller, env_config)  # zero: torque drive; impedance baselines: feedback
    out_dir = Path(out_dir)
    u = env_config.user
    head = {"controller": controller, "engine": engine, "drive": env_config.drive, "seed": seed,
            "patterns": str(patterns) if patterns is not None else "dataset sets", **(header or {})}
    summary: dict[str, Any] = {"out_dir": str(out_dir), "stages": {}}
    for stage in stages:
        pats = stage_pattern_set(stage, desired, unseen, override)
        prot = build_protocol(stage, pats, baseline, seed=seed, kp_range=u.kp_range, kd_range=u.kd_range,
                              torque_limit_range=u.torque_limit_range, scales=tuple(scales),
                              repetitions=repetitions)
        t0 = time.perf_counter()
        if engine == "mjx":
            from exojax.eval.rollout import run_protocol
            from exojax.sim.env import ExoGaitEnv

            env = ExoGaitEnv(env_config, model=model, desired=pats, baseline=baseline)
            ctrl = C.make(controller, env, policy_dir=policy_dir)
            result = run_protocol(env, prot, ctrl, seed=seed, batch_size=batch_size)
        else:
            from exojax.eval import native_rollout as N
            from exojax.sim.native import NativeExoGaitEnv

            env = NativeExoGaitEnv(env_config, model=model, desired=pats, baseline=baseline)
            result = N.run_protocol_native(env, prot, N.make(controller, env, policy_dir=policy_dir), seed=seed)
        wall = time.perf_counter() - t0
        s = write_stage(out_dir, stage, prot, result, header={**head, "wall_s (incl. compile)": f"{wall:.0f}"},
                        metrics_csv=metrics_csv)
        s["wall_s"] = wall
        summary["stages"][stage] = s
    (out_dir / "settings.json").write_text(json.dumps(
        {**head, "stages": list(stages), "scales": list(scales), "repetitions": repetitions,
         "unseen_set": str(unseen_set)}, indent=2) + "\n")
    return summary


def _load_run_config(run_dir: Path):
    config = run_dir / "config.toml"
    if not config.is_file():
        raise FileNotFoundError(f"{config} does not exist: {run_dir} is not a run folder")
    from exojax.experiment import load_experiment

    return load_experiment(config)


def evaluate_run(run_dir: str | Path, *, stages=(1, 2), controller: str = "policy", engine: str = "mjx",
                 patterns: str | Path | None = None, seed: int | None = None,
                 repetitions: int | None = None) -> dict:
    """Evaluate a run folder: writes DIR/eval/<controller>[-mujoco][-<patterns>]/; returns the summary.

    The env, protocol seed (default: the run's eval.seed), scales and repetitions come from
    DIR/config.toml; the policy from DIR/policy/.
    """
    run_dir = Path(run_dir)
    cfg = _load_run_config(run_dir)
    policy_dir = run_dir / "policy"
    if controller == "policy" and not (policy_dir / "manifest.json").is_file():
        raise FileNotFoundError(f"{policy_dir}/manifest.json does not exist: export the run first (exojax export)")
    out = run_dir / "eval" / output_name(controller, engine, patterns)
    return evaluate(cfg.env, out, stages=stages, controller=controller, engine=engine, patterns=patterns,
                    seed=cfg.eval.seed if seed is None else seed, scales=cfg.eval.scales,
                    repetitions=cfg.eval.repetitions if repetitions is None else repetitions,
                    unseen_set=cfg.eval.unseen_set, policy_dir=policy_dir if controller == "policy" else None,
                    metrics_csv=run_dir / "metrics.csv", header={"run": str(run_dir)})
