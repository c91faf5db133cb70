"""`exojax evaluate`: Stage 1 / Stage 2 tables and figures for a run or a baseline controller.

    exojax evaluate DIR [--stage 1|2|val|all|1,val...|robust] [--patterns FOLDER] [--timing assigned|own]
                        [--controller policy|pd|computed-torque|oracle|mpc|zero] [--engine mjx|mujoco]
                        [--seed N] [--repetitions N] [--out PARENT] [--force]
    exojax evaluate --config experiments/default.toml --controller pd --out DIR [...]

The first form evaluates a training run (DIR/config.toml, DIR/policy/) into
DIR/eval/<controller>[-mujoco][-<patterns folder>]/ (PARENT/... with --out). The second
evaluates a baseline controller on an experiment's env without a trained run, into
DIR/<controller>[...]/. `--stage val` runs the validation set (sources in neither Stage 1 nor
Stage 2) with Stage 2's protocol: choose options and checkpoints on it and on Stage 1, never on
Stage 2. A folder holding an evaluation with other settings is refused
(--force replaces it); the result table and the Markdown path are printed at the end.
`--stage robust` runs the robustness grid (`exojax.eval.robust`: Stage 1 patterns under latency,
noise, mass, friction, torque, user strength, spasticity and perturbation conditions) into the
same folder, as robust_*.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from exojax.config import ConfigError

HELP = "evaluate a run or a baseline controller on the Stage 1 / 2 protocol (tables, figures)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `exojax evaluate`."""
    parser.add_argument("run_dir", nargs="?", type=Path, help="training run folder (config.toml, policy/)")
    parser.add_argument("--stage", default="all",
                        help="protocol stage: 1, 2, val (the validation set, Stage 2's protocol), a comma-separated "
                             "list such as 1,val, or all = 1,2 (default: all); robust = the robustness grid on the "
                             "Stage 1 patterns (exojax.eval.robust)")
    parser.add_argument("--patterns", type=Path, default=None,
                        help="pattern folder (dataset format): replaces the unseen set in stage 2, the desired set in "
                             "stage 1")
    parser.add_argument("--timing", choices=("assigned", "own"), default=None,
                        help="stage 2 (and val) stride times: assigned = the paper's protocol, each pattern assigned "
                             "to a speed class by rank of its stride time and run at that class's stride time; own = "
                             "each pattern at its own stride time and speed class (default: assigned for the "
                             "shipped unseen set, own for a --patterns folder); the assignment is printed and "
                             "written to settings.json and stage2.md")
    parser.add_argument("--controller", choices=("policy", "pd", "computed-torque", "oracle", "mpc", "zero"),
                        default=None,
                        help="controller (default: policy for a run, pd with --config); mpc = sampling MPC on the "
                             "simulator itself around the run's policy, or around the driver with --config "
                             "(exojax.eval.mpc; evaluation only, slow: use --repetitions 1)")
    parser.add_argument("--mpc", default=None, metavar="HORIZON,SAMPLES,KNOTS,SIGMA",
                        help="the planner of --controller mpc (default 16,32,4,0.5: 32 sequences over 16 control "
                             "steps, perturbations of sigma 0.5 held over 4 pieces)")
    parser.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx",
                        help="mjx (batched, default) or native mujoco (the exported numpy policy)")
    parser.add_argument("--seed", type=int, default=None, help="protocol seed (default: the config's eval.seed)")
    parser.add_argument("--repetitions", type=int, default=None,
                        help="episodes per pattern x scale (default: the config's eval.repetitions, 10)")
    parser.add_argument("--config", type=Path, default=None, help="experiment TOML, to evaluate without a run")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (with --config), e.g. env.user.kp_range=[50,150]")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (with --config); with DIR: instead of DIR/eval")
    parser.add_argument("--force", action="store_true",
                        help="replace an evaluation with other settings in the output folder (default: refuse)")


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print the overall MAE table and where the Markdown went."""
    from exojax.eval.protocol import parse_stages
    from exojax.eval.run import evaluate, evaluate_run, format_summary, output_name

    if args.repetitions is not None and args.repetitions < 1:
        raise ConfigError(f"--repetitions {args.repetitions}: must be >= 1")
    if args.stage == "robust":
        return _run_robust(args)
    stages = parse_stages(args.stage, option="--stage")
    mpc_settings = _mpc_settings(args.mpc, args.controller)
    if args.run_dir is not None:
        if args.config is not None:
            raise ConfigError("give either a run folder DIR or --config, not both")
        summary = evaluate_run(args.run_dir, stages=stages, controller=args.controller or "policy",
                               engine=args.engine, patterns=args.patterns, seed=args.seed,
                               repetitions=args.repetitions, timing=args.timing, force=args.force, out=args.out,
                               mpc_settings=mpc_settings)
    else:
        controller, cfg = _baseline_config(args)
        out = args.out / output_name(controller, args.engine, args.patterns)
        summary = evaluate(cfg.env, out, stages=stages, controller=controller, engine=args.engine,
                           patterns=args.patterns, seed=cfg.eval.seed if args.seed is None else args.seed,
                           scales=cfg.eval.scales,
                           repetitions=cfg.eval.repetitions if args.repetitions is None else args.repetitions,
                           unseen_set=cfg.eval.unseen_set, validation_set=cfg.eval.validation_set,
                           timing=args.timing, force=args.force,
                           header={"config": str(args.config) if args.config else "defaults"},
                           mpc_settings=mpc_settings)
    print(format_summary(summary))
    return 0


def _mpc_settings(text: str | None, controller: str | None):
    """`--mpc HORIZON,SAMPLES,KNOTS,SIGMA` as `exojax.eval.mpc.Settings` (None without it)."""
    if text is None:
        return None
    if controller != "mpc":
        raise ConfigError(f"--mpc {text}: applies to --controller mpc only")
    from exojax.eval.mpc import Settings

    parts = text.split(",")
    try:
        horizon, samples, knots, sigma = int(parts[0]), int(parts[1]), int(parts[2]), float(parts[3])
    except (ValueError, IndexError):
        raise ConfigError(f"--mpc {text}: expected HORIZON,SAMPLES,KNOTS,SIGMA, e.g. 16,32,4,0.5") from None
    if len(parts) != 4:
        raise ConfigError(f"--mpc {text}: expected 4 comma-separated values, got {len(parts)}")
    return Settings(horizon, samples, knots, sigma)


def _baseline_config(args: argparse.Namespace) -> tuple[str, Any]:
    """(controller, ExperimentConfig) of an evaluation without a run folder: a baseline on --config or the defaults."""
    if args.out is None:
        raise ConfigError("without a run folder, give --out DIR (and optionally --config FILE)")
    controller = args.controller or "pd"
    if controller == "policy":
        raise ConfigError("--controller policy needs a run folder DIR (its policy/)")
    from exojax.experiment import ExperimentConfig, load_experiment

    if args.config is None and args.overrides:
        raise ConfigError("--set needs --config")
    return controller, load_experiment(args.config, args.overrides) if args.config is not None else ExperimentConfig()


def _run_robust(args: argparse.Namespace) -> int:
    """`--stage robust`: the robustness grid of a run or of a baseline controller."""
    from exojax.eval import robust
    from exojax.eval.run import output_name

    if args.patterns is not None or args.timing is not None:
        raise ConfigError("--stage robust runs the Stage 1 patterns: --patterns and --timing do not apply")
    if args.run_dir is not None:
        if args.config is not None:
            raise ConfigError("give either a run folder DIR or --config, not both")
        summary = robust.evaluate_robust_run(args.run_dir, controller=args.controller or "policy", engine=args.engine,
                                             seed=args.seed, repetitions=args.repetitions, force=args.force,
                                             out=args.out)
    else:
        controller, cfg = _baseline_config(args)
        summary = robust.evaluate_robust(
            cfg.env, args.out / output_name(controller, args.engine), controller=controller, engine=args.engine,
            seed=cfg.eval.seed if args.seed is None else args.seed,
            repetitions=robust.REPETITIONS if args.repetitions is None else args.repetitions,
            header={"config": str(args.config) if args.config else "defaults"}, force=args.force)
    print(robust.format_summary(summary))
    return 0
