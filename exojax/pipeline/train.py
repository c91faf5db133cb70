"""`exojax train`: train an experiment into a run folder, or resume an interrupted run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exojax.config import ConfigError
from exojax.pipeline.process_setup import add_process_arguments

HELP = "train DDPG on an experiment config into a run folder (or --resume an interrupted run)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE [--set k=v ...] [--seed N] [--out DIR] | --resume DIR."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", type=Path, help="experiment TOML (e.g. experiments/quick.toml)")
    src.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its newest checkpoint")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set agent.actor_lr=3e-4 (repeatable)")
    parser.add_argument("--seed", type=int, default=None, help="the run's seed (overrides `seed` in the file)")
    parser.add_argument("--out", type=Path, default=None,
                        help="run folder (default runs/<name>-seed<N>-<timestamp>); must be new, empty, or hold "
                             "this same run (then it is continued)")
    parser.add_argument("--progress", choices=["auto", "bar", "lines", "none"], default=None,
                        help="progress display (default: train.progress of the config)")
    parser.add_argument("--evaluate", action="store_true",
                        help="when training is complete, evaluate the policy on the config's eval.stages "
                             "(`exojax evaluate`), so one command trains, exports and evaluates")
    add_process_arguments(parser)
    parser.add_argument("--stop-after", type=int, default=None, metavar="CHUNKS",
                        help="stop after CHUNKS chunks (checkpointed; continue with --resume), "
                             "e.g. to fit a batch-queue time limit")


def run(args: argparse.Namespace) -> int:
    """Create or reopen the run folder, lock it, train."""
    from exojax import __version__
    from exojax.experiment import load_experiment
    from exojax.pipeline import runs
    from exojax.pipeline import tensorboard as tb
    from exojax.parallel import barrier
    from exojax.pipeline.process_setup import (check_devices, enable_compile_cache, join_processes,
                                               sigterm_as_interrupt)
    from exojax.pipeline.run_folder_train import train_run_folder

    if args.stop_after is not None and args.stop_after < 1:
        raise ConfigError(f"--stop-after {args.stop_after}: must be >= 1")
    join_processes(args)
    if args.resume is not None:
        if args.set or args.seed is not None or args.out is not None:
            raise ConfigError("--resume DIR continues DIR exactly as configured: --set, --seed and --out do not "
                              "apply (start a new run with --config for other settings)")
        run_dir = args.resume
        cfg = runs.read_config(run_dir)
        runs.check_version(cfg, run_dir / runs.CONFIG, __version__)
        tb.require(cfg.train.tensorboard, run_dir / runs.CONFIG)
        resume, require = True, True
    else:
        cfg = load_experiment(args.config, list(args.set)).replace(exojax_version=__version__)
        if args.seed is not None:
            try:
                cfg = cfg.replace(seed=args.seed)
            except ValueError as err:
                # Name the option the user typed (not a `seed = N` key of the file or of --set).
                raise ConfigError(str(err).replace(f"seed = {args.seed}", f"--seed {args.seed}", 1)) from None
        tb.require(cfg.train.tensorboard)  # before any folder is made
        check_devices(cfg)
        run_dir, resume = runs.claim_run_dir(cfg, args.out)
        require = False
        if resume:
            runs.check_version(runs.read_config(run_dir), run_dir / runs.CONFIG, __version__)
            print(f"exojax train: {run_dir} holds this same run; continuing it", file=sys.stderr)
    barrier("exojax folder checked")  # every process has read the folder before process 0 writes to it
    run_dir.mkdir(parents=True, exist_ok=True)
    enable_compile_cache()
    argv = sys.argv[1:]
    with runs.RunLock(run_dir), sigterm_as_interrupt():
        try:
            result = train_run_folder(run_dir, cfg, resume=resume, require_checkpoint=require,
                                      stop_after=args.stop_after, progress=args.progress, argv=argv)
        except KeyboardInterrupt:
            return 130
    if not runs.writes_here():
        return 0
    print(f"run folder: {result.run_dir}  ({result.env_steps:,d}/{result.total_env_steps:,d} env steps, "
          f"{'complete' if result.complete else 'stopped'})")
    if args.evaluate and result.complete:
        from exojax.eval.run import format_summary
        from exojax.pipeline.export import load_evaluate_run

        out = load_evaluate_run()(run_dir, stages=tuple(cfg.eval.stages), controller="policy", engine="mjx")
        print(format_summary(out))
    return 0
