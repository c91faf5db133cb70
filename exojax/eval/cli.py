"""`exojax evaluate`: Stage 1 / Stage 2 tables and figures for a run or a baseline controller.

    exojax evaluate DIR [--stage 1|2|all] [--patterns FOLDER] [--controller policy|pd|computed-torque|oracle|zero]
                        [--engine mjx|mujoco] [--seed N] [--repetitions N]
    exojax evaluate --config experiments/default.toml --controller pd --out DIR [...]

The first form evaluates a training run (DIR/config.toml, DIR/policy/) into
DIR/eval/<controller>[-mujoco][-<patterns folder>]/. The second evaluates a baseline
controller on an experiment's env without a trained run, into DIR/<controller>[...]/.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "evaluate a run or a baseline controller on the Stage 1 / 2 protocol (tables, figures)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `exojax evaluate`."""
    parser.add_argument("run_dir", nargs="?", type=Path, help="training run folder (config.toml, policy/)")
    parser.add_argument("--stage", choices=("1", "2", "all"), default="all", help="protocol stage (default: all)")
    parser.add_argument("--patterns", type=Path, default=None,
                        help="pattern folder (dataset format): replaces the unseen set in stage 2, the desired set in stage 1")
    parser.add_argument("--controller", choices=("policy", "pd", "computed-torque", "oracle", "zero"), default=None,
                        help="controller (default: policy for a run, pd with --config)")
    parser.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx",
                        help="mjx (batched, default) or native mujoco (the exported numpy policy)")
    parser.add_argument("--seed", type=int, default=None, help="protocol seed (default: the config's eval.seed)")
    parser.add_argument("--repetitions", type=int, default=None,
                        help="episodes per pattern x scale (default: the config's eval.repetitions, 10)")
    parser.add_argument("--config", type=Path, default=None, help="experiment TOML, to evaluate without a run")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (with --config), e.g. env.user.kp_range=[50,150]")
    parser.add_argument("--out", type=Path, default=None, help="output folder (with --config)")


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print where the tables went and the overall MAE."""
    from exojax.eval.run import evaluate, evaluate_run, output_name

    stages = (1, 2) if args.stage == "all" else (int(args.stage),)
    if args.repetitions is not None and args.repetitions < 1:
        raise ValueError(f"--repetitions {args.repetitions}: must be >= 1")
    if args.run_dir is not None:
        if args.config is not None or args.out is not None:
            raise ValueError("give either a run folder DIR or --config with --out, not both")
        summary = evaluate_run(args.run_dir, stages=stages, controller=args.controller or "policy",
                               engine=args.engine, patterns=args.patterns, seed=args.seed,
                               repetitions=args.repetitions)
    else:
        if args.out is None:
            raise ValueError("without a run folder, give --out DIR (and optionally --config FILE)")
        controller = args.controller or "pd"
        if controller == "policy":
            raise ValueError("--controller policy needs a run folder DIR (its policy/)")
        from exojax.experiment import ExperimentConfig, load_experiment

        cfg = load_experiment(args.config, args.overrides) if args.config is not None else ExperimentConfig()
        if args.config is None and args.overrides:
            raise ValueError("--set needs --config")
        out = args.out / output_name(controller, args.engine, args.patterns)
        summary = evaluate(cfg.env, out, stages=stages, controller=controller, engine=args.engine,
                           patterns=args.patterns, seed=cfg.eval.seed if args.seed is None else args.seed,
                           scales=cfg.eval.scales,
                           repetitions=cfg.eval.repetitions if args.repetitions is None else args.repetitions,
                           unseen_set=cfg.eval.unseen_set,
                           header={"config": str(args.config) if args.config else "defaults"})
    print(f"wrote {summary['out_dir']}")
    for stage, s in summary["stages"].items():
        mae = ", ".join(f"{r['joint']} {r['mae_deg_mean']:.2f} ± {r['mae_deg_sd']:.2f}" for r in s["overall"])
        print(f"stage {stage}: {s['episodes']} episodes, {s['failures']} failures, MAE deg: {mae}"
              f" ({s['wall_s']:.0f} s)")
    return 0
