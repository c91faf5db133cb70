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
    parser.add_argument("--stages", default="1",
                        help="evaluation stages with --engine, e.g. 1, 1,2 or 1,val (default 1)")


def parse_stages(text: str) -> tuple[int | str, ...]:
    """'1,2' -> (1, 2); '1,val' -> (1, 'val'): stages 1, 2 and val (the validation set)."""
    from exojax.eval.protocol import parse_stages as parse

    return parse(text, option="--stages")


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
    # train.export = "best": the best params kept in the newest checkpoint, else its own
    params, step, env_steps, selected = policy_io.restore_export(cfg, env, run_dir / runs.CHECKPOINTS)
    folder = args.out if args.out is not None else run_dir / runs.POLICY
    folder, what = policy_io.export_safely(params, cfg, env, folder, step=step, env_steps=env_steps, force=args.force,
                                           selected=selected)
    best = " (the best validation)" if selected else ""
    print(f"policy {what}: {folder} (checkpoint iteration {step}{best}, {env_steps:,d} env steps)")
    if args.engine is not None:
        evaluate_run = load_evaluate_run()
        result = evaluate_run(run_dir, stages=stages, controller="policy", engine=args.engine)
        print(f"evaluated {run_dir} with {args.engine}: {summarize(result)}")
        if args.engine == "mujoco":
            print(sim_to_sim(run_dir, stages, result))
    return 0


def sim_to_sim(run_dir: Path, stages: tuple[int | str, ...], result: object) -> str:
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
