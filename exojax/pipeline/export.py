"""`exojax export`: (re-)export a run's policy from its newest checkpoint; optionally check it in native MuJoCo."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from exojax.config import ConfigError

HELP = "export a run's policy (actor.npz + manifest.json) from its newest checkpoint; --engine mujoco checks it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """RUN [--out FOLDER] [--force] [--engine mujoco|mjx] [--stages 1,2]."""
    parser.add_argument("run_dir", type=Path, metavar="RUN", help="run folder written by `exojax train`")
    parser.add_argument("--out", type=Path, default=None, help="export here instead of RUN/policy")
    parser.add_argument("--force", action="store_true", help="replace an existing, different export")
    parser.add_argument("--engine", choices=["mujoco", "mjx"], default=None,
                        help="then evaluate RUN/policy with this engine (mujoco = sim-to-sim check in native "
                             "MuJoCo, via `exojax evaluate`'s evaluate_run)")
    parser.add_argument("--stages", default="1", help="evaluation stages with --engine, e.g. 1 or 1,2 (default 1)")


def parse_stages(text: str) -> tuple[int, ...]:
    """'1,2' -> (1, 2); only stages 1 and 2 exist."""
    try:
        stages = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise ConfigError(f"--stages {text!r}: expected a comma-separated list of 1 and 2") from None
    if not stages or any(s not in (1, 2) for s in stages):
        raise ConfigError(f"--stages {text!r}: expected a comma-separated list of 1 and 2")
    return stages


def load_evaluate_run() -> Callable[..., dict]:
    """`exojax.eval.run.evaluate_run`, imported on use (it pulls in jax and MJX)."""
    from exojax.eval.run import evaluate_run

    return evaluate_run


def run(args: argparse.Namespace) -> int:
    """Restore the newest checkpoint's params and export them; evaluate with --engine."""
    from exojax import __version__
    from exojax.experiment import make_env
    from exojax.pipeline import policy_io, runs

    run_dir = args.run_dir
    cfg = runs.read_config(run_dir)
    stages = parse_stages(args.stages)
    if args.engine is not None and args.out is not None:
        raise ConfigError("--engine evaluates RUN/policy (what `exojax evaluate` reads): leave out --out to check "
                          "an export")
    if cfg.exojax_version and cfg.exojax_version != __version__:
        print(f"note: {run_dir} was trained with exojax {cfg.exojax_version}, this is {__version__}",
              file=sys.stderr)
    env = make_env(cfg.env)
    params, step, env_steps = policy_io.restore_params(cfg, env, run_dir / runs.CHECKPOINTS)
    folder = args.out if args.out is not None else run_dir / runs.POLICY
    folder, what = policy_io.export_safely(params, cfg, env, folder, step=step, env_steps=env_steps, force=args.force)
    print(f"policy {what}: {folder} (checkpoint iteration {step}, {env_steps:,d} env steps)")
    if args.engine is not None:
        evaluate_run = load_evaluate_run()
        result = evaluate_run(run_dir, stages=stages, controller="policy", engine=args.engine)
        print(f"evaluated {run_dir} with {args.engine}: {summarize(result)}")
        if args.engine == "mujoco":
            print(sim_to_sim(run_dir, stages, result))
    return 0


def sim_to_sim(run_dir: Path, stages: tuple[int, ...], result: dict) -> str:
    """MAE per joint, MJX vs native MuJoCo, where both evaluations of RUN/policy exist."""
    from exojax.pipeline.runs import eval_overall

    lines = []
    for s in stages:
        native = eval_overall(result, run_dir, s, folder="policy-mujoco") or {}
        mjx = eval_overall(None, run_dir, s, folder="policy")
        if mjx is None:
            lines.append(f"stage {s}: no MJX evaluation in {run_dir / 'eval' / 'policy'} to compare with "
                         f"(run `exojax evaluate {run_dir} --stage {s}`)")
            continue
        parts = [f"{j} {mjx[j]:.2f} / {native[j]:.2f}" for j in mjx if j in native]
        lines.append(f"stage {s} MAE deg, MJX / MuJoCo: " + ", ".join(parts))
    return "\n".join(lines)


def summarize(result: dict) -> str:
    """Where evaluate_run's result was written (its `out_dir`)."""
    return str(result["out_dir"])
