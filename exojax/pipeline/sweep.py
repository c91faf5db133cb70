"""`exojax sweep`: seeds x a grid of sweepable hyperparameters, trained as ONE vmapped program.

Members share every structural setting (network widths, num_envs, batch, env, ...); each has
its own seed and its own values of the scalars in `ddpg.SWEEPABLE` (carried as arrays in
the train state, so the chunk is one SPMD program of `vmap(chunk)`). The roles live in their own
modules: `sweep_grid` (seeds, grid, members), `sweep_folder` (folder rules, resume),
`sweep_train` (training, periodic checkpoints of the whole sweep), `sweep_export` (each
member's checkpoint, policy and evaluation), `sweep_ensemble` (`--ensemble`) and
`sweep_summary` (summary.csv / summary.md / members.csv). This module is the command line.

Member k is a full run folder `DIR/members/<k>/`, so `exojax evaluate` / `export` work on
it. With `--ensemble` the members are also combined into `DIR/ensemble/` (`exojax
ensemble`: the mean of their actions), evaluated on the same stages, and summarised as the
sources `ensemble_stage<s>` / `ensemble_val` (grid values "all"). With train.eval_every every
member's actor runs the validation protocol between chunks (one compiled program, members
in turn), and train.export = "best" exports each member's best. `--resume DIR` continues an
interrupted (or `--stop-after`) sweep from its newest intact checkpoint, bitwise as if it had
not stopped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exojax.config import ConfigError
from exojax.pipeline.process_setup import add_process_arguments
from exojax.pipeline.sweep_folder import SweepSpec

HELP = "train seeds x a hyperparameter grid as one vmapped program; export, evaluate and summarise every member"
DEFAULT_SEEDS, DEFAULT_STAGES = "0-3", "1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE --seeds 0-7 [--grid agent.actor_lr=1e-3,3e-4 ...] [--out DIR] [--stages 1] | --resume DIR."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", type=Path, help="experiment TOML")
    src.add_argument("--resume", type=Path, metavar="DIR",
                     help="continue the interrupted sweep in DIR from its newest checkpoint, exactly as configured")
    parser.add_argument("--seeds", default=None, help=f"seeds: 0-7, 0,3,5 or 4 (default {DEFAULT_SEEDS})")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="values of a sweepable hyperparameter, e.g. agent.actor_lr=1e-3,3e-4 (repeatable: "
                             "the grid is their product)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value for every member")
    parser.add_argument("--out", type=Path, default=None,
                        help="sweep folder (default runs/<name>-sweep-<timestamp>); must be new, empty, or hold this "
                             "same sweep unfinished (then it is continued)")
    parser.add_argument("--stages", default=None,
                        help="evaluation stages per member, e.g. 1, 1,2 or 1,2,val (val: the validation set; "
                             f"default {DEFAULT_STAGES})")
    parser.add_argument("--no-eval", action="store_true", help="train and export only; summarise training MAE")
    parser.add_argument("--ensemble", action="store_true",
                        help="also combine all members into DIR/ensemble (mean action) and evaluate it")
    parser.add_argument("--progress", choices=["auto", "bar", "lines", "none"], default=None)
    add_process_arguments(parser)
    parser.add_argument("--stop-after", type=int, default=None, metavar="CHUNKS",
                        help="stop after CHUNKS chunks (checkpointed; continue with --resume)")


def _spec(args: argparse.Namespace, version: str) -> SweepSpec:
    """The sweep the options describe (validated before any folder is made)."""
    from exojax.experiment import load_experiment
    from exojax.pipeline import tensorboard as tb
    from exojax.pipeline.export import parse_stages
    from exojax.pipeline.sweep_grid import members_of, parse_grid, parse_seeds

    cfg = load_experiment(args.config, list(args.set)).replace(exojax_version=version)
    tb.require(cfg.train.tensorboard)  # every member gets its own members/<k>/tensorboard/
    seeds = parse_seeds(args.seeds or DEFAULT_SEEDS)
    grid = parse_grid(args.grid, cfg.agent)
    spec = SweepSpec(cfg=cfg, seeds=tuple(seeds), grid=tuple((k, tuple(v)) for k, v in grid),
                     stages=parse_stages(args.stages or DEFAULT_STAGES), evaluate=not args.no_eval,
                     ensemble=args.ensemble)
    n_members = len(members_of(seeds, grid))
    if args.ensemble and n_members < 2:
        raise ConfigError(f"--ensemble needs at least 2 members, the sweep has {n_members}")
    return spec


def run(args: argparse.Namespace) -> int:
    """Validate, claim or reopen the folder, train all members in one program, export, evaluate, summarise."""
    from exojax import __version__
    from exojax.pipeline import runs
    from exojax.pipeline import sweep_folder
    from exojax.pipeline import tensorboard as tb
    from exojax.parallel import barrier
    from exojax.pipeline.process_setup import (check_devices, enable_compile_cache, join_processes,
                                               sigterm_as_interrupt)

    if args.stop_after is not None and args.stop_after < 1:
        raise ConfigError(f"--stop-after {args.stop_after}: must be >= 1")
    join_processes(args)
    if args.resume is not None:
        given = [opt for opt, v in (("--seeds", args.seeds), ("--grid", args.grid), ("--set", args.set),
                                    ("--out", args.out), ("--stages", args.stages), ("--no-eval", args.no_eval),
                                    ("--ensemble", args.ensemble)) if v]
        if given:
            raise ConfigError(f"--resume DIR continues DIR exactly as configured: {', '.join(given)} do not apply "
                              "(start a new sweep with --config for other settings)")
        out = args.resume
        spec = sweep_folder.open_for_resume(out, __version__)
        tb.require(spec.cfg.train.tensorboard, out / runs.SWEEP_CONFIG)
        resume, require = True, True
    else:
        spec = _spec(args, __version__)
        check_devices(spec.cfg)
        out = args.out if args.out is not None else Path("runs") / f"{spec.cfg.name}-sweep-{runs.timestamp()}"
        resume, require = sweep_folder.claim(out, spec, __version__), False
        if resume:
            print(f"exojax sweep: {out} holds this same sweep, unfinished; continuing it", file=sys.stderr)
    barrier("exojax folder checked")  # every process has read the folder before process 0 writes to it
    out.mkdir(parents=True, exist_ok=True)
    enable_compile_cache()
    with runs.RunLock(out), sigterm_as_interrupt():
        try:
            return run_sweep(out, spec, resume=resume, require_checkpoint=require, stop_after=args.stop_after,
                             progress=args.progress)
        except KeyboardInterrupt:
            return 130


def run_sweep(out: Path, spec: SweepSpec, *, resume: bool, require_checkpoint: bool, stop_after: int | None,
              progress: str | None) -> int:
    """Train (or continue) the sweep in `out`; when complete, export, evaluate and summarise every member."""
    from exojax.pipeline.export import load_evaluate_run
    from exojax.pipeline.sweep_ensemble import ensemble_rows
    from exojax.pipeline.sweep_export import evaluate_members, export_members
    from exojax.pipeline.sweep_summary import summarize, write_tables
    from exojax.pipeline.sweep_train import train_sweep

    attempt, state, complete = train_sweep(out, spec, resume=resume, require_checkpoint=require_checkpoint,
                                           stop_after=stop_after, progress=progress, argv=sys.argv[1:])
    if not complete:
        attempt.finish("stopped")
        print(f"sweep folder: {out}  (stopped; continue with `exojax sweep --resume {out}`)")
        return 0
    export_members(attempt, state)
    if not attempt.writer:  # processes 1.. of a multi-process sweep: training and checkpoints done
        return 0
    names = [k for k, _ in spec.grid]
    members = attempt.info["members"]
    evaluate_run = load_evaluate_run() if spec.evaluate else None
    results = evaluate_members(attempt, members, spec.stages, evaluate_run)
    rows = summarize(results, names)
    if spec.ensemble:
        rows += ensemble_rows(out, [m.dir for m in attempt.members], spec.stages, evaluate_run, names, attempt.log)
    paths = write_tables(out, rows, results, names, f"Sweep {spec.cfg.name}: {len(members)} members")
    attempt.finish("complete")
    attempt.log(f"summary: {', '.join(str(p) for p in paths)}")
    print(paths[1].read_text(), file=sys.stdout)
    return 0
