"""`exojax sweep`: seeds x a grid of sweepable hyperparameters, trained as ONE vmapped program.

Members share every structural setting (network widths, num_envs, batch, env, ...); each has
its own seed and its own values of the scalars in `ddpg.SWEEPABLE` (carried as arrays in
the train state, so the chunk is one `pmap(vmap(chunk))`). Member k is a full run folder
`DIR/members/<k>/` (config.toml with its seed and values, metrics.csv, checkpoints/,
policy/, tensorboard/ with train.tensorboard = true), so `exojax evaluate` / `export` work on
it; the sweep then evaluates each member and writes `DIR/summary.csv` + `summary.md` (per grid
point and joint: mean and SD across seeds of the MAE in degrees) and `DIR/members.csv` (one row
per member). With `--ensemble` the members are also combined into `DIR/ensemble/` (`exojax
ensemble`: the mean of their actions, measured steadier than any one seed out of distribution),
evaluated on the same stages, and summarised as the sources `ensemble_stage<s>` /
`ensemble_val` (grid values "all"). With train.eval_every every member's actor runs the
validation protocol between chunks (one compiled program, members in turn:
`exojax.pipeline.validation`), and train.export = "best" exports each member's best.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from exojax.config import ConfigError

HELP = "train seeds x a hyperparameter grid as one vmapped program; export, evaluate and summarise every member"
SUMMARY_COLUMNS = ("source", "joint", "seeds", "mae_deg_mean", "mae_deg_sd")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE --seeds 0-7 [--grid agent.actor_lr=1e-3,3e-4 ...] [--out DIR] [--stages 1] [--no-eval]."""
    parser.add_argument("--config", type=Path, required=True, help="experiment TOML")
    parser.add_argument("--seeds", default="0-3", help="seeds: 0-7, 0,3,5 or 4 (default 0-3)")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="values of a sweepable hyperparameter, e.g. agent.actor_lr=1e-3,3e-4 (repeatable: "
                             "the grid is their product)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value for every member")
    parser.add_argument("--out", type=Path, default=None, help="sweep folder (default runs/<name>-sweep-<timestamp>)")
    parser.add_argument("--stages", default="1",
                        help="evaluation stages per member, e.g. 1, 1,2 or 1,2,val (val: the validation set; "
                             "default 1)")
    parser.add_argument("--no-eval", action="store_true", help="train and export only; summarise training MAE")
    parser.add_argument("--ensemble", action="store_true",
                        help="also combine all members into DIR/ensemble (mean action) and evaluate it")
    parser.add_argument("--progress", choices=["auto", "bar", "lines", "none"], default=None)


def parse_seeds(text: str) -> list[int]:
    """'0-7' -> 0..7; '0,3,5' -> [0, 3, 5]; '4' -> [4]; ranges and lists mix ('0-2,9')."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (None, None)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                seeds += list(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except (TypeError, ValueError):
            raise ConfigError(f"--seeds {text!r}: expected e.g. 0-7, 0,3,5 or 4 (non-negative integers)") from None
    if not seeds or any(s < 0 or s >= 2**32 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds {text!r}: need distinct non-negative integers below 2^32")
    return seeds


def sweepable_keys() -> list[str]:
    """The grid keys a sweep accepts (agent.<field> for every ddpg.SWEEPABLE field)."""
    from exojax.agents.ddpg.config import SWEEPABLE

    return [f"agent.{k}" for k in SWEEPABLE]


def parse_grid(items: Sequence[str], agent: Any) -> list[tuple[str, list[float]]]:
    """['agent.actor_lr=1e-3,3e-4'] -> [('actor_lr', [0.001, 0.0003])], validated against `agent`.

    A key that is not sweepable (it would change the compiled program: widths, num_envs,
    env settings, ...) fails with the list of the sweepable ones.
    """
    import dataclasses

    allowed = sweepable_keys()
    out: list[tuple[str, list[float]]] = []
    seen: set[str] = set()
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,... (e.g. agent.actor_lr=1e-3,3e-4)")
        key, raw = (s.strip() for s in item.split("=", 1))
        full = key if key.startswith("agent.") else f"agent.{key}"
        if full not in allowed:
            known = {f.name for f in dataclasses.fields(agent)}
            what = "is not sweepable: it changes the compiled program (run separate `exojax train` runs for it)" \
                if full.split(".", 1)[1] in known or not key.startswith("agent.") else "is not an agent setting"
            raise ConfigError(f"--grid {key} {what}; sweepable: {', '.join(allowed)}")
        name = full.split(".", 1)[1]
        if name in seen:
            raise ConfigError(f"--grid {key} is given twice")
        seen.add(name)
        try:
            values = [float(v) for v in raw.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(f"--grid {item!r}: values must be numbers separated by commas") from None
        if not values or len(set(values)) != len(values):
            raise ConfigError(f"--grid {item!r}: need one or more distinct values")
        for v in values:
            try:
                agent.replace(**{name: v})
            except ValueError as err:
                raise ConfigError(f"--grid {key}={v:g}: {err}") from None
        out.append((name, values))
    return out


def members_of(seeds: Sequence[int], grid: Sequence[tuple[str, Sequence[float]]]) -> list[dict[str, Any]]:
    """Members in order grid point (outer) x seed (inner): {member, seed, point, hparams}."""
    names = [k for k, _ in grid]
    points = list(itertools.product(*[v for _, v in grid])) if grid else [()]
    out = []
    for p, values in enumerate(points):
        for s in seeds:
            out.append({"member": len(out), "seed": int(s), "point": p, "hparams": dict(zip(names, values))})
    return out


def summarize(members: Sequence[dict[str, Any]], grid_names: Sequence[str]) -> list[dict[str, Any]]:
    """Per grid point x source (train / stage1 / stage2 / val) x joint: mean and SD (ddof 1) across seeds.

    members: dicts with "point", "hparams" and "mae" = {source: {joint: MAE deg}}.
    """
    import numpy as np

    rows = []
    points: dict[int, list[dict[str, Any]]] = {}
    for m in members:
        points.setdefault(m["point"], []).append(m)
    for _, group in sorted(points.items()):
        sources: list[str] = []
        for m in group:
            sources += [s for s in m["mae"] if s not in sources]
        for src in sources:
            joints: list[str] = []
            for m in group:
                joints += [j for j in m["mae"].get(src, {}) if j not in joints]
            for j in joints:
                vals = np.asarray([m["mae"][src][j] for m in group if j in m["mae"].get(src, {})], np.float64)
                vals = vals[np.isfinite(vals)]
                row = {k: group[0]["hparams"][k] for k in grid_names}
                row.update({"source": src, "joint": j, "seeds": int(vals.size),
                            "mae_deg_mean": float(vals.mean()) if vals.size else math.nan,
                            "mae_deg_sd": float(vals.std(ddof=1)) if vals.size > 1 else (0.0 if vals.size else
                                                                                      math.nan)})
                rows.append(row)
    return rows


def summary_markdown(rows: Sequence[dict[str, Any]], grid_names: Sequence[str], title: str) -> str:
    """Summary rows as Markdown: one line per grid point x source, one column per joint ("mean ± SD")."""
    table: dict[tuple, dict[str, Any]] = {}
    joints: list[str] = []
    for r in rows:
        key = tuple(r[k] for k in grid_names) + (r["source"],)
        line = table.setdefault(key, {**{k: r[k] for k in grid_names}, "source": r["source"], "seeds": r["seeds"]})
        mean, sd = float(r["mae_deg_mean"]), float(r["mae_deg_sd"])
        line[r["joint"]] = ("-" if not math.isfinite(mean) else f"{mean:.2f}" if not math.isfinite(sd) else
                            f"{mean:.2f} ± {sd:.2f}")
        if r["joint"] not in joints:
            joints.append(r["joint"])
    from exojax.tabular import markdown_table

    cols = [*grid_names, "source", "seeds", *joints]
    lines = [f"# {title}", "", "MAE per joint in degrees: mean ± SD across seeds (source train = the last "
             "chunk's training episodes; stage1 / stage2 = the evaluation protocol, deterministic policy; "
             "ensemble_stage<s> = all members' mean action, one policy).", ""]
    lines += markdown_table(cols, ([_grid_cell(line.get(c, "-")) for c in cols] for line in table.values()))
    return "\n".join(lines) + "\n"


def _grid_cell(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def run(args: argparse.Namespace) -> int:
    """Validate, train all members in one program, export, evaluate, summarise."""
    from exojax import __version__
    from exojax.experiment import load_experiment
    from exojax.pipeline import export as export_cli
    from exojax.pipeline import runs

    cfg = load_experiment(args.config, list(args.set)).replace(exojax_version=__version__)
    from exojax.pipeline import tensorboard as tb

    tb.require(cfg.train.tensorboard)  # every member gets its own members/<k>/tensorboard/
    seeds = parse_seeds(args.seeds)
    grid = parse_grid(args.grid, cfg.agent)
    stages = export_cli.parse_stages(args.stages)
    members = members_of(seeds, grid)
    if args.ensemble and len(members) < 2:
        raise ConfigError(f"--ensemble needs at least 2 members, the sweep has {len(members)}")
    from exojax.pipeline.trainer import check_devices

    check_devices(cfg)
    out = args.out if args.out is not None else Path("runs") / f"{cfg.name}-sweep-{runs.timestamp()}"
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise runs.RunFolderError(f"--out {out} exists and is not empty; a sweep needs a new or empty folder "
                                  "(nothing is overwritten)")
    out.mkdir(parents=True, exist_ok=True)
    from exojax.pipeline.trainer import enable_compile_cache

    enable_compile_cache()
    with runs.RunLock(out):
        return _run_sweep(out, cfg, seeds, grid, members, stages, evaluate=not args.no_eval, progress=args.progress,
                          ensemble=args.ensemble)


def _run_sweep(out: Path, cfg: Any, seeds: list[int], grid: list[tuple[str, list[float]]],
               members: list[dict[str, Any]], stages: tuple[int | str, ...], *, evaluate: bool, progress: str | None,
               ensemble: bool = False) -> int:
    import jax
    import numpy as np

    from exojax.agents import ddpg
    from exojax.experiment import make_env, save_resolved, tracked_joints
    from exojax.pipeline import metrics as mlib
    from exojax.pipeline import policy_io, runs
    from exojax.pipeline import tensorboard as tb
    from exojax.eval.protocol import stage_prefix
    from exojax.pipeline.export import load_evaluate_run
    from exojax.pipeline.trainer import Progress, RunLog, compile_chunk, plan

    log = RunLog(out / "sweep.log")
    names = [k for k, _ in grid]
    joints = tracked_joints(cfg.env)
    columns = mlib.columns(joints, validation=cfg.train.eval_every > 0)
    save_resolved(cfg, out / "sweep.toml")
    member_cfgs, dirs = [], []
    for m in members:
        mc = cfg.replace(name=f"{cfg.name}-m{m['member']}", seed=m["seed"], agent=cfg.agent.replace(**m["hparams"]))
        d = out / "members" / str(m["member"])
        d.mkdir(parents=True, exist_ok=True)
        save_resolved(mc, d / runs.CONFIG)
        runs.write_csv(d / runs.METRICS, [], columns)
        member_cfgs.append(mc)
        dirs.append(d)
        m["dir"] = str(d.relative_to(out))
    n_dev = jax.device_count()
    meta = {"exojax_version": cfg.exojax_version, "jax_version": jax.__version__, "devices": n_dev,
            "seeds": seeds, "grid": {k: v for k, v in grid}, "stages": list(stages), "members": members,
            "created": time.strftime("%Y-%m-%d %H:%M:%S"), "status": "running"}
    runs.write_run_json(out, meta)
    log(f"exojax sweep: {len(members)} members ({len(seeds)} seeds x {len(members) // len(seeds)} grid points) "
        f"of {cfg.name} in one program, {n_dev} XLA device(s); folder {out}")

    total_iters, n = plan(cfg)
    total_steps = total_iters * cfg.agent.num_envs
    env = make_env(cfg.env)
    hp = {k: [m["hparams"][k] for m in members] for k in names}
    t0 = time.perf_counter()
    state = ddpg.init_sweep(env, cfg.agent, [m["seed"] for m in members], hp)
    jax.block_until_ready(state)
    init_s = time.perf_counter() - t0
    chunk = ddpg.make_sweep_chunk(env, cfg.agent, n)
    fn, compile_s = compile_chunk(chunk, state)
    log(f"compiled: init {init_s:.1f} s, sweep chunk {compile_s:.1f} s (kept out of the steps/s figures)")
    vals = None
    if cfg.train.eval_every:  # one compiled validation program, run for every member's actor in turn
        from exojax.eval.validation import Validator
        from exojax.pipeline.validation import VAL_CURVE, TrainingValidation

        validator = Validator(cfg)
        vals = [TrainingValidation(mc, env, validator) for mc in member_cfgs]
        log(f"validation every {cfg.train.eval_every:,d} env steps and at the end: {len(validator)} episodes per "
            f"member; exported policies: {cfg.train.export}")
    prog = Progress(progress or cfg.train.progress, total_steps * len(members), 0, log)
    done, train_s, k_chunk = 0, 0.0, 0
    histories: list[list[dict[str, Any]]] = [[] for _ in members]
    boards = [tb.MetricsBoard(d) for d in dirs] if cfg.train.tensorboard else []
    while done < total_iters:
        steps_before = done * cfg.agent.num_envs
        t1 = time.perf_counter()
        state, m = fn(state)
        host = {k: np.asarray(v)[0] for k, v in jax.device_get(m).items()}  # device 0: (members,)
        dt = time.perf_counter() - t1
        done += n
        k_chunk += 1
        train_s += dt
        evaluated = vals is not None and vals[0].due(steps_before, done * cfg.agent.num_envs,
                                                      final=done >= total_iters)
        for i, d in enumerate(dirs):
            row = mlib.chunk_row({k: v[i] for k, v in host.items()}, joints, chunk=k_chunk, iterations=n,
                                 num_envs=cfg.agent.num_envs, updates_per_iteration=cfg.agent.updates_per_iteration,
                                 wall_s=dt, elapsed_s=train_s, compile_s=compile_s if k_chunk == 1 else None)
            if evaluated:  # member i's params, as a single run's (host copy: the next chunk donates the state)
                params = ddpg.unreplicate(jax.tree.map(lambda x, i=i: x[:, i], state.params))
                row.update(vals[i].evaluate(params, iteration=done, env_steps=row["env_steps"]))
                log(f"member {i}: " + vals[i].line(row), echo=prog.mode == "lines")
            histories[i].append(row)
            runs.append_csv(d / runs.METRICS, row, columns)
            if boards:
                boards[i].write(row)
            if evaluated:
                vals[i].draw(histories[i], d / VAL_CURVE)
        ret = float(np.nanmean(host["episode/return"])) if np.isfinite(host["episode/return"]).any() else math.nan
        rate = n * cfg.agent.num_envs * len(members) / dt
        eta = train_s / k_chunk * ((total_iters - done) // n)
        line = (f"chunk {k_chunk:>4d}  env steps per member {done * cfg.agent.num_envs:,d}/{total_steps:,d}  "
                f"mean return {ret:9.2f}  {rate:,.0f} env steps/s (all members)  ETA {mlib.fmt_duration(eta)}")
        prog.update(n * cfg.agent.num_envs * len(members), line, f"{rate:,.0f} steps/s")
    prog.close()
    for board in boards:
        board.close()
    log(f"trained {len(members)} x {total_steps:,d} env steps in {train_s:.1f} s "
        f"({len(members) * total_steps / max(train_s, 1e-9):,.0f} env steps/s) + compile {init_s + compile_s:.1f} s")

    step = done
    for i, (mc, d) in enumerate(zip(member_cfgs, dirs)):
        mstate = jax.tree.map(lambda x, i=i: x[:, i], state)  # (devices, ...) layout of a single run
        ddpg.save(d / runs.CHECKPOINTS, mstate, config=mc.agent, metrics=histories[i],
                  keep=cfg.train.keep_checkpoints, save_buffer=cfg.train.save_buffer,
                  **(vals[i].checkpoint_args() if vals is not None else {}))
        params = ddpg.unreplicate(mstate.params)
        env_steps = int(np.asarray(jax.device_get(mstate.env_steps)).reshape(-1)[0])
        mstep, selected, member_info = step, None, {}
        if vals is not None:
            params, mstep, env_steps, selected = vals[i].export_choice(params, step, env_steps)
            member_info = {"export": vals[i].summary()} if vals[i].summary() is not None else {}
        policy_io.export_params(params, mc, env, d / runs.POLICY, step=mstep, env_steps=env_steps, selected=selected)
        runs.write_run_json(d, {"exojax_version": mc.exojax_version, "jax_version": jax.__version__, "devices": n_dev,
                                "status": "complete", "sweep": str(out), "member": i, **member_info})
    log(f"exported {len(members)} policies to {out / 'members'}/<k>/policy")

    results: list[dict[str, Any]] = []
    evaluate_run = load_evaluate_run() if evaluate else None
    for i, (mem, d) in enumerate(zip(members, dirs)):
        last = histories[i][-1] if histories[i] else {}
        mae: dict[str, dict[str, float]] = {"train": {j: float(last.get(f"mae_{j}_deg", math.nan)) for j in joints}}
        if evaluate_run is not None:
            res = evaluate_run(d, stages=stages, controller="policy", engine="mjx")
            for s in stages:
                mae[stage_prefix(s)] = runs.eval_overall(res, d, s)
            log(f"evaluated member {i} (seed {mem['seed']}, {mem['hparams']})")
        results.append({**mem, "mae": mae, "final_return": last.get("episode_return", math.nan)})

    rows = summarize(results, names)
    if ensemble:
        rows += _ensemble_rows(out, dirs, stages, evaluate_run, names, log)
    cols = [*names, *SUMMARY_COLUMNS]
    runs.write_csv(out / "summary.csv", rows, cols)
    (out / "summary.md").write_text(summary_markdown(rows, names, f"Sweep {cfg.name}: {len(members)} members"))
    mrows, mcols = [], ["member", "seed", *names, "final_return"]
    for r in results:
        row = {"member": r["member"], "seed": r["seed"], **r["hparams"], "final_return": r["final_return"]}
        for src, per in r["mae"].items():
            for j, v in per.items():
                row[f"{src}_mae_{j}_deg"] = v
                if f"{src}_mae_{j}_deg" not in mcols:
                    mcols.append(f"{src}_mae_{j}_deg")
        mrows.append(row)
    runs.write_csv(out / "members.csv", mrows, mcols)
    meta.update(status="complete", train_s=round(train_s, 3), compile_s=round(init_s + compile_s, 3))
    runs.write_run_json(out, meta)
    log(f"summary: {out / 'summary.md'}, {out / 'summary.csv'}, {out / 'members.csv'}")
    print((out / "summary.md").read_text(), file=sys.stdout)
    return 0


def _ensemble_rows(out: Path, dirs: list[Path], stages: tuple[int | str, ...], evaluate_run: Any, names: Sequence[str],
                   log: Any) -> list[dict[str, Any]]:
    """Combine the members into out/ensemble, evaluate it; its summary rows (source ensemble_stage<s>)."""
    from exojax.eval.protocol import stage_prefix
    from exojax.pipeline import ensemble as ensemble_lib
    from exojax.pipeline.runs import eval_overall

    folder = out / "ensemble"
    ensemble_lib.write_safely(dirs, folder)
    log(f"ensemble of {len(dirs)} members: {folder / 'policy'}")
    if evaluate_run is None:
        return []
    res = evaluate_run(folder, stages=stages, controller="policy", engine="mjx")
    rows = []
    for s in stages:
        ov = eval_overall(res, folder, s)
        for j, v in ov.items():
            rows.append({**{k: "all" for k in names}, "source": f"ensemble_{stage_prefix(s)}", "joint": j,
                         "seeds": len(dirs),
                         "mae_deg_mean": v, "mae_deg_sd": math.nan})
        log(f"evaluated the ensemble, stage {s}: " + ", ".join(f"{j} {v:.2f}" for j, v in ov.items()))
    return rows
