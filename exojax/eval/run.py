"""Evaluate a controller on the paper's Stage 1 / Stage 2 protocol (and the validation stage); write tables and figures.

`evaluate_run(DIR, ...)` evaluates a training run folder (DIR/config.toml, DIR/policy/);
`evaluate(env_config, out_dir, ...)` runs any controller on an EnvConfig without a run
(the PD / computed-torque / zero baselines). Output folder (under DIR/eval/ for a run):
`<controller>[-mujoco][-<patterns folder name>]/`, suffixes only when given, with

- `stage{n}_overall.csv` (joint, mae_deg_mean, mae_deg_sd, episodes; rows hip, knee, ankle;
  `val_*` for the validation stage, as every file below),
- `stage{n}_by_speed.csv`, `_by_subject.csv` (baseline subject), `_by_scale.csv` (desired
  scale), `_by_baseline_scale.csv`: the same statistics per group,
- `stage{n}_episodes.csv`: one row per episode (spec, MAE per joint, return, failure,
  interaction and safety metrics), `stage{n}_safety.csv`: the safety and interaction metrics
  per joint (`tables.safety`), `stage{n}.md`: every table in degrees, and PNG figures
  (`stage{n}_tracking.png`, `stage{n}_box_{speed,subject,scale,baseline_scale}.png`,
  `training_reward.png` when DIR/metrics.csv exists).

Patterns: Stage 1 runs the mean pattern of every speed class of the desired set; Stage 2 the
unseen set; the validation stage `"val"` the validation set (`eval.validation_set`), with Stage
2's protocol and timing (options and checkpoints are chosen on it and on Stage 1, never on
Stage 2). `patterns` (a folder in the dataset format) replaces the unseen set in Stage 2;
in Stage 1 it replaces the desired set: its `mean` pattern per speed class, or, when it has
none, every pattern at its own stride time. Stage 2 timing: `assigned` (the paper's: each
pattern assigned to a speed class and run at that class's stride time, `exojax.eval.protocol`)
or `own` (each pattern at its own stride time, labelled with its own speed class); default
`assigned` for the configured unseen set, `own` for any other `patterns` folder. The
assignment used is printed and written to settings.json and stage2.md (val.md). Episodes with a
physics failure stay in the tables (their MAE is over the steps before the failure) and are
counted in the Markdown.

Results are never mixed: a folder that holds an evaluation with other settings (`COMPARED`)
is refused (EvalFolderError) before anything compiles, unless `force`; with the same
settings a rerun replaces the stages it runs and keeps the others (so `--stage val` adds the
validation tables beside an earlier Stage 1 / 2 evaluation).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from exojax.config import ConfigError
from exojax.eval import tables
from exojax.eval.protocol import REPETITIONS, SCALES, build_protocol, check_stage, stage_patterns, stage_prefix

GROUPS = (
    ("by_speed", "speed_class", "speed class"),
    ("by_subject", "baseline_subject", "baseline subject"),
    ("by_scale", "scale", "desired scale"),
    ("by_baseline_scale", "baseline_scale", "baseline scale"),
)
SAFETY_TITLE = ("Safety and interaction (per joint; means over episodes of each episode's peak |torque| N m, RMS "
                "torque rate N m/s, peak |power| W, % of steps at the torque limit / a joint limit; user mean "
                "|torque| N m)")
STAGE_TITLES = {1: "Stage 1 (seen patterns)", 2: "Stage 2 (unseen patterns)",
                "val": "Validation (sources in neither Stage 1 nor Stage 2)"}
ENGINES = ("mjx", "mujoco")
TIMINGS = ("assigned", "own")
SETTINGS = "settings.json"
# What makes two evaluations in one folder the same; anything else (wall time, paths of the
# run folder) may differ between reruns.
COMPARED = ("controller", "engine", "patterns", "seed", "scales", "repetitions", "stages", "timing", "unseen_set",
            "validation_set")
# settings.json written before `timing` / `validation_set` existed: always the rank assignment, the shipped set
LEGACY = {"timing": "assigned", "validation_set": "validation"}


class EvalFolderError(FileExistsError):
    """An output folder that holds an evaluation with other settings."""


def output_name(controller: str, engine: str = "mjx", patterns: str | Path | None = None) -> str:
    """`<controller>[-mujoco][-<patterns folder name>]`: every variant gets its own folder."""
    name = controller
    if engine == "mujoco":
        name += "-mujoco"
    if patterns is not None:
        name += f"-{Path(patterns).resolve().name}"
    return name


def default_timing(patterns: str | Path | None, unseen_set: str | Path = "unseen") -> str:
    """Stage 2 timing when none is given: `assigned` for the configured unseen set, `own` for a user's folder."""
    from exojax.gait.pattern import resolve_set_folder

    if patterns is None or Path(patterns).resolve() == resolve_set_folder(unseen_set).resolve():
        return "assigned"
    return "own"


def stage_pattern_set(stage, desired, unseen, override=None, timing: str = "assigned"):
    """The desired patterns of `stage`, with a user's folder `override` (a PatternSet) if given.

    Stage 2 with timing `assigned`: each pattern runs at the stride time of its assigned
    speed class (`stage_patterns`); `own`: at its own stride time, with its own class label.
    Stage "val": the same, with the validation set as `unseen` (no override).
    """
    from exojax.gait import PatternSet

    stage = check_stage(stage)
    if timing not in TIMINGS:
        raise ConfigError(f"timing {timing!r}: must be one of {', '.join(TIMINGS)}")
    if stage in (2, "val"):
        source = override if override is not None and stage == 2 else unseen
        if timing == "own":
            if source is None or len(source) == 0:
                raise ConfigError(f"stage {stage} needs a non-empty pattern set")
            return PatternSet(tuple(source), source.folder, source.set)
        return stage_patterns(stage, desired, source)
    if override is None:
        return stage_patterns(1, desired)
    if any(p.statistic == "mean" for p in override):
        return stage_patterns(1, override)
    return PatternSet(tuple(override), override.folder, override.set)


def assignment(patterns, source) -> list[dict]:
    """Per pattern: the speed class and stride time it runs at, and its own (from `source`, the folder's set)."""
    own = {p.name: p for p in source}
    return [{"pattern": p.name, "speed_class": p.speed_class, "stride_time_s": round(float(p.stride_time_s), 4),
             "own_speed_class": own[p.name].speed_class,
             "own_stride_time_s": round(float(own[p.name].stride_time_s), 4)} for p in patterns]


def _timing_note(timing: str) -> str:
    if timing == "assigned":
        return ("assigned: each pattern runs at the stride time of the speed class it is assigned to (the paper's "
                "protocol; --timing own keeps its own)")
    return "own: each pattern runs at its own stride time and speed class (--timing assigned: the paper's assignment)"


def assignment_lines(rows: list[dict], timing: str, stage=2) -> list[str]:
    """The Stage 2 (or validation) assignment as text, one line per pattern: pattern -> speed class -> stride time."""
    lines = [f"stage {stage} timing: {_timing_note(timing)}"]
    for r in rows:
        own = "" if timing == "own" else f" (own: {r['own_speed_class']}, {r['own_stride_time_s']:.3f} s)"
        lines.append(f"  {r['pattern']} -> {r['speed_class']} -> {r['stride_time_s']:.3f} s{own}")
    return lines


def _assignment_markdown(rows: list[dict], timing: str) -> list[str]:
    table = [{"pattern": r["pattern"], "speed class": r["speed_class"], "stride time (s)": f"{r['stride_time_s']:.3f}",
              "own speed class": r["own_speed_class"], "own stride time (s)": f"{r['own_stride_time_s']:.3f}"}
             for r in rows]
    return [tables.markdown(table, f"Pattern timing ({_timing_note(timing)})")]


def settings_diff(old: dict[str, Any], new: dict[str, Any], keys: tuple[str, ...] = COMPARED) -> list[str]:
    """The `keys` settings that differ between two settings.json contents, as 'key: old -> new'."""
    new = json.loads(json.dumps(new))  # tuples -> lists, as read back
    diff = []
    for k in keys:
        a = old.get(k, LEGACY.get(k))
        if k == "patterns" and a not in (None, "dataset sets"):
            a = str(Path(a).resolve())  # older files hold the path as typed
        if a != new.get(k):
            diff.append(f"{k}: {a!r} -> {new.get(k)!r}")
    return diff


def _result_files(out_dir: Path) -> list[Path]:
    """The files an evaluation writes (and only those: a rerun never deletes anything else)."""
    if not out_dir.is_dir():
        return []
    names = {SETTINGS, "training_reward.png"}
    return sorted(f for f in out_dir.iterdir()
                  if f.is_file() and (f.name in names or f.name.startswith(("stage1", "stage2", "val_", "val."))))


def check_output(out_dir: str | Path, settings: dict[str, Any], *, force: bool = False) -> tuple[list[Path], dict]:
    """Refuse (EvalFolderError) an `out_dir` holding an evaluation with other settings, unless `force`.

    Returns the earlier result files to replace (none for a new folder; with the same settings,
    those of the stages in `settings["stages"]`) and the earlier settings.json to extend (empty
    when nothing is kept). Call before any compile.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise EvalFolderError(f"{out_dir} exists and is not a folder")
    old_files = _result_files(out_dir)
    if force or not old_files:
        return old_files, {}
    hint = "pass --force to replace it, or --out another folder"
    path = out_dir / SETTINGS
    if not path.is_file():
        raise EvalFolderError(f"{out_dir} holds evaluation results without {SETTINGS} (interrupted, or written "
                              f"by an older exojax); refusing to mix results: {hint}")
    try:
        old = json.loads(path.read_text())
    except ValueError as err:
        raise EvalFolderError(f"{path}: not valid JSON ({err}); refusing to overwrite {out_dir}: {hint}") from None
    diff = settings_diff(old, settings, keys=tuple(k for k in COMPARED if k != "stages"))
    if diff:
        raise EvalFolderError(f"{out_dir} already holds an evaluation with other settings ({'; '.join(diff)}); "
                              f"refusing to overwrite it: {hint}")
    runs = tuple(stage_prefix(st) for st in settings["stages"])
    return [f for f in old_files if f.name == SETTINGS or f.name.startswith(runs)], old


class BatchProgress:
    """Episodes done in a stage: a tqdm bar on a terminal, else one line per call."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.label, self.bar, self.done = total, label, None, 0
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit="episode", file=self.stream)

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.done)
        else:
            print(f"{self.label}: {done}/{total} episodes", file=self.stream, flush=True)
        self.done = done

    def close(self) -> None:
        """End the bar (a no-op for lines)."""
        if self.bar is not None:
            self.bar.close()


def format_summary(summary: dict) -> str:
    """The overall MAE per joint (mean ± SD, deg) of every stage and where its Markdown is."""
    rows = []
    for stage, s in summary["stages"].items():
        row = {"stage": stage, "episodes": s["episodes"], "failures": s["failures"]}
        row.update({r["joint"]: f"{r['mae_deg_mean']:.2f} ± {r['mae_deg_sd']:.2f}" for r in s["overall"]})
        rows.append(row)
    lines = [tables.markdown(rows, "Overall MAE (deg, mean ± SD over episodes)").rstrip("\n"), ""]
    for stage, s in summary["stages"].items():
        wall = f" ({s['wall_s']:.0f} s)" if "wall_s" in s else ""
        lines.append(f"stage {stage}: {s.get('markdown', summary['out_dir'])}{wall}")
    return "\n".join(lines)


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
        # the user's columns exist for the affected leg's joints; the other leg's rows carry NaN
        # (as in the safety table), so every row has the same columns
        user = f"user_torque_{j}_mean_abs" in episodes[0]
        for col, key in (("user_abs_torque_nm", f"user_torque_{j}_mean_abs"),
                         ("user_abs_work_j", f"user_abs_work_{j}_j"), ("user_net_work_j", f"user_work_{j}_j")):
            row[col] = mean(key) if user else float("nan")
        out.append(row)
    return out


def write_stage(out_dir: Path, stage, protocol, result, *, header: dict[str, Any],
                metrics_csv: Path | None = None, timing: list[dict] | None = None) -> dict:
    """Write the CSV / Markdown tables and figures of one stage (1, 2 or "val"); returns its summary.

    `timing`: the Stage 2 / validation assignment rows (`assignment`), shown under the header.
    """
    from exojax.eval import figures

    out_dir.mkdir(parents=True, exist_ok=True)
    p = stage_prefix(stage)
    episodes = _episode_rows(protocol, result)
    tables.write_csv(out_dir / f"{p}_episodes.csv", episodes)
    overall = tables.overall(episodes)
    tables.write_csv(out_dir / f"{p}_overall.csv", overall)
    md = [f"# {STAGE_TITLES[stage]}: controller `{header['controller']}`, engine `{header['engine']}`", ""]
    md += [f"- {k}: {v}" for k, v in header.items()]
    fails = int(sum(e["failure"] for e in episodes))
    md += [f"- episodes: {len(episodes)}, physics failures: {fails}", "",
           "MAE = mean absolute tracking error of one episode (degrees); mean ± SD over episodes.", ""]
    if timing is not None:
        md += _assignment_markdown(timing, header.get("timing", "assigned"))
    md.append(tables.markdown(overall, "Overall MAE (deg)"))
    for suffix, key, label in GROUPS:
        rows = tables.grouped(episodes, key)
        tables.write_csv(out_dir / f"{p}_{suffix}.csv", rows)
        md.append(tables.markdown(tables.pivot_by_joint(rows, key), f"MAE by {label} (deg, mean ± SD)"))
    md.append(tables.markdown(_interaction_table(episodes, result.joint_names),
                              "Interaction (means over episodes: |torque| per step in N m, work per episode in J)"))
    share = float(np.mean([e["exo_share"] for e in episodes]))
    md += [f"Exo share of the affected leg's joint torque, sum|exo| / (sum|exo| + sum|user|): {share:.2f}", ""]
    safety = tables.safety(episodes, result.joint_names)
    tables.write_csv(out_dir / f"{p}_safety.csv", safety)
    md.append(tables.markdown(safety, SAFETY_TITLE))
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
    return {"overall": overall, "episodes": len(episodes), "failures": fails, "markdown": str(out_dir / f"{p}.md"),
            "files": sorted(str(f.name) for f in out_dir.glob(f"{p}*"))}


def evaluate(env_config, out_dir: str | Path, *, stages=(1, 2), controller: str = "pd", engine: str = "mjx",
             patterns: str | Path | None = None, seed: int = 0, scales=SCALES, repetitions: int = REPETITIONS,
             unseen_set: str = "unseen", validation_set: str = "validation", policy_dir: str | Path | None = None,
             metrics_csv: Path | None = None, batch_size: int = 200, header: dict | None = None,
             timing: str | None = None, force: bool = False, stream: TextIO | None = None,
             mpc_settings=None) -> dict:
    """Run `controller` on the protocol's `stages` (1, 2, "val") for `env_config`; write everything to `out_dir`.

    timing: Stage 2 and validation timing (`TIMINGS`; default `default_timing`; the validation
    set is the shipped one, or `validation_set`, never `patterns`). force: replace an
    evaluation with other settings in `out_dir`. Progress and the plan go to `stream` (stderr).
    mpc_settings: the planner of controller `mpc` (`exojax.eval.mpc.Settings`, default its defaults).
    """
    from exojax import gait
    from exojax.eval import controllers as C

    log = stream if stream is not None else sys.stderr
    if engine not in ENGINES:
        raise ConfigError(f"engine {engine!r}: must be one of {', '.join(ENGINES)}")
    if controller not in C.NAMES:
        raise ConfigError(f"controller {controller!r}: must be one of {', '.join(C.NAMES)}")
    stages = tuple(check_stage(s) for s in stages)
    if not stages or len(set(stages)) != len(stages):
        raise ConfigError(f"stages {stages}: must be distinct entries of 1, 2, 'val'")
    if patterns is not None and "val" in stages:
        raise ConfigError("--patterns replaces the desired set in stage 1 and the unseen set in stage 2; the "
                         f"validation stage always runs the configured validation set ({validation_set}): "
                         "evaluate it without --patterns")
    timing = default_timing(patterns, unseen_set) if timing is None else timing
    if timing not in TIMINGS:
        raise ConfigError(f"timing {timing!r}: must be one of {', '.join(TIMINGS)}")
    # Load every pattern set first: a malformed folder stops before any compile.
    override = gait.load_set(patterns) if patterns is not None else None
    desired = gait.load_set(env_config.desired_set)
    baseline = gait.load_set(env_config.baseline_set)
    unseen = gait.load_set(unseen_set) if 2 in stages and override is None else None
    validation = gait.load_set(validation_set) if "val" in stages else None
    env_config = C.env_config_for(controller, env_config)  # zero: torque drive; impedance baselines: feedback
    out_dir = Path(out_dir)
    u = env_config.user
    plans = []
    for stage in stages:
        held_out = validation if stage == "val" else unseen
        pats = stage_pattern_set(stage, desired, held_out, override, timing)
        prot = build_protocol(stage, pats, baseline, seed=seed, kp_range=u.kp_range, kd_range=u.kd_range,
                              torque_limit_range=u.torque_limit_range, scales=tuple(scales),
                              repetitions=repetitions)
        rows = None
        if stage in (2, "val"):
            rows = assignment(pats, override if override is not None and stage == 2 else held_out)
        plans.append((stage, pats, prot, rows))
    if controller == "mpc":
        from exojax.eval.mpc import Settings

        mpc_settings = Settings() if mpc_settings is None else mpc_settings
        batch_size = min(batch_size, mpc_settings.batch_episodes)
        header = {**(header or {}), "mpc": ", ".join(f"{k} {v}" for k, v in mpc_settings.as_dict().items())}
    elif mpc_settings is not None:
        raise ConfigError(f"mpc settings given for controller {controller!r}: they apply to controller 'mpc' only")
    settings = {"controller": controller, "engine": engine, "drive": env_config.drive, "seed": seed,
                "patterns": str(Path(patterns).resolve()) if patterns is not None else "dataset sets",
                **(header or {}), "stages": list(stages), "scales": list(scales), "repetitions": repetitions,
                "unseen_set": str(unseen_set), "validation_set": str(validation_set), "timing": timing}
    _prepare_output(out_dir, settings, {stage: r for stage, *_, r in plans if r is not None}, force=force, log=log)
    from exojax.sim.model import build_model

    model = build_model(env_config.model)
    head = {k: settings[k] for k in ("controller", "engine", "drive", "seed", "patterns", *(header or {}))}
    summary: dict[str, Any] = {"out_dir": str(out_dir), "stages": {}}
    for i, (stage, pats, prot, rows) in enumerate(plans):
        if engine == "mjx" and i == 0:
            print("compiling the evaluation (about a minute)", file=log, flush=True)
        progress = BatchProgress(len(prot), f"stage {stage}", log)
        t0 = time.perf_counter()
        try:
            result = _rollout(engine, env_config, model, pats, baseline, prot, controller, policy_dir=policy_dir,
                              seed=seed, batch_size=batch_size, progress=progress, mpc_settings=mpc_settings)
        finally:
            progress.close()
        wall = time.perf_counter() - t0
        stage_head = {**head, **({"timing": timing} if stage in (2, "val") else {}),
                      "wall_s (incl. compile)": f"{wall:.0f}"}
        s = write_stage(out_dir, stage, prot, result, header=stage_head, metrics_csv=metrics_csv, timing=rows)
        s["wall_s"] = wall
        summary["stages"][stage] = s
    return summary


def _prepare_output(out_dir: Path, settings: dict[str, Any], rows: dict[Any, list[dict]], *, force: bool,
                    log: TextIO) -> None:
    """Check the folder (before any compile), print the Stage 2 / validation assignments, write settings.json."""
    stale, kept = check_output(out_dir, settings, force=force)
    for stage, r in rows.items():
        print("\n".join(assignment_lines(r, settings["timing"], stage)), file=log)
    for f in stale:  # same settings (or --force): the old results of these stages go, none are mixed
        f.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    # The stages kept from the earlier evaluation stay listed, with their assignments.
    order = {1: 0, 2: 1, "val": 2}
    stages = sorted({*kept.get("stages", []), *settings["stages"]}, key=order.__getitem__)
    assigned = {k: kept[k] for k in ("stage2_assignment", "val_assignment") if kept.get(k) is not None}
    assigned |= {"stage2_assignment": rows[2]} if 2 in rows else {}
    assigned |= {"val_assignment": rows["val"]} if "val" in rows else {}
    assigned.setdefault("stage2_assignment", None)
    (out_dir / SETTINGS).write_text(json.dumps({**settings, "stages": stages, **assigned}, indent=2) + "\n")


def stage_env(env_config, model, pats, baseline, controller: str, *, policy_dir=None, mpc_settings=None):
    """(env, controller) of one stage in MJX, as `evaluate` runs it: an ExoGaitEnv on the stage's
    patterns (env_config from `controllers.env_config_for(controller, ...)`) and `controllers.make`."""
    from exojax.eval import controllers as C
    from exojax.sim.env import ExoGaitEnv

    env = ExoGaitEnv(env_config, model=model, desired=pats, baseline=baseline)
    return env, C.make(controller, env, policy_dir=policy_dir, mpc_settings=mpc_settings)


def _rollout(engine: str, env_config, model, pats, baseline, prot, controller: str, *, policy_dir, seed: int,
             batch_size: int, progress: Callable[[int, int], None], mpc_settings=None):
    """Build the env of one stage and run its protocol (the compile and the rollouts)."""
    if engine == "mjx":
        from exojax.eval.rollout import run_protocol

        env, ctrl = stage_env(env_config, model, pats, baseline, controller, policy_dir=policy_dir,
                              mpc_settings=mpc_settings)
        return run_protocol(env, prot, ctrl, seed=seed, batch_size=batch_size, progress=progress)
    from exojax.eval import native_rollout as N
    from exojax.sim.native import NativeExoGaitEnv

    env = NativeExoGaitEnv(env_config, model=model, desired=pats, baseline=baseline)
    return N.run_protocol_native(env, prot, N.make(controller, env, policy_dir=policy_dir), seed=seed,
                                 progress=progress)


def _load_run_config(run_dir: Path):
    config = run_dir / "config.toml"
    if not config.is_file():
        raise FileNotFoundError(f"{config} does not exist: {run_dir} is not a run folder")
    from exojax.experiment import load_experiment

    return load_experiment(config)


def evaluate_run(run_dir: str | Path, *, stages=(1, 2), controller: str = "policy", engine: str = "mjx",
                 patterns: str | Path | None = None, seed: int | None = None,
                 repetitions: int | None = None, timing: str | None = None, force: bool = False,
                 out: str | Path | None = None, mpc_settings=None) -> dict:
    """Evaluate a run folder: writes DIR/eval/<controller>[-mujoco][-<patterns>]/; returns the summary.

    The env, protocol seed (default: the run's eval.seed), scales, repetitions and the unseen
    and validation sets come from DIR/config.toml; the policy from DIR/policy/. `out` replaces DIR/eval as the parent
    folder; timing and force as in `evaluate`.
    """
    from exojax.eval import controllers as C

    run_dir = Path(run_dir)
    cfg = _load_run_config(run_dir)
    policy_dir = run_dir / "policy"
    if controller in C.WITH_POLICY and not (policy_dir / "manifest.json").is_file():
        raise FileNotFoundError(f"{policy_dir}/manifest.json does not exist: export the run first (exojax export)")
    folder = (run_dir / "eval" if out is None else Path(out)) / output_name(controller, engine, patterns)
    return evaluate(cfg.env, folder, stages=stages, controller=controller, engine=engine, patterns=patterns,
                    seed=cfg.eval.seed if seed is None else seed, scales=cfg.eval.scales,
                    repetitions=cfg.eval.repetitions if repetitions is None else repetitions,
                    unseen_set=cfg.eval.unseen_set, validation_set=cfg.eval.validation_set,
                    policy_dir=policy_dir if controller in C.WITH_POLICY else None,
                    metrics_csv=run_dir / "metrics.csv", header={"run": str(run_dir)}, timing=timing, force=force,
                    mpc_settings=mpc_settings)
