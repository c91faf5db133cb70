"""Evaluate a run's kept checkpoints, with the online or the target (Polyak-averaged) actor.

Which policy to ship is a choice: DDPG's online actor moves with every update, its target
actor is an exponential average of it (tau per update). This script exports each requested
(checkpoint, actor) pair into its own folder beside the run and runs the evaluation protocol
there, so nothing in the run itself is touched:

    python experiments/checkpoint_eval.py runs/default [--steps 14000 15700] [--actor both] [--stages 1,2]

Writes RUN_checkpoints/<iteration>-<actor>/ (config.toml with `train.export_actor` set to
that actor, policy/, eval/policy/...) and
prints the overall MAE table of every variant. Selecting a variant by its Stage 2 numbers
would be selecting on the test set: use Stage 1 (training patterns) to choose.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import shutil
import sys
from pathlib import Path

from exojax.devices import configure_host_devices, quiet_mjx_import


def main(argv: list[str] | None = None) -> int:
    """Export and evaluate every requested (checkpoint, actor) variant; print one table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--steps", type=int, nargs="*", default=None, help="checkpoint iterations (default: all kept)")
    p.add_argument("--actor", choices=["online", "target", "both"], default="both")
    p.add_argument("--stages", default="1,2")
    a = p.parse_args(argv)
    configure_host_devices()
    quiet_mjx_import()
    import orbax.checkpoint as ocp

    from exojax.eval.run import evaluate_run
    from exojax.experiment import make_env, save_resolved
    from exojax.pipeline import policy_io, runs
    from exojax.pipeline.export import parse_stages

    run_dir = a.run_dir
    cfg = runs.read_config(run_dir)
    stages = parse_stages(a.stages)
    ckpt = run_dir / runs.CHECKPOINTS
    kept = sorted(ocp.CheckpointManager(ckpt.resolve()).all_steps())
    steps = a.steps if a.steps else kept
    missing = [s for s in steps if s not in kept]
    if missing:
        raise SystemExit(f"{ckpt}: no checkpoint at iteration(s) {missing}; kept: {kept}")
    actors = ["online", "target"] if a.actor == "both" else [a.actor]
    env = make_env(cfg.env)
    out_root = run_dir.parent / f"{run_dir.name}_checkpoints"
    rows = []
    for step in steps:
        params, it, env_steps = policy_io.restore_params(cfg, env, ckpt, step=step)
        for actor in actors:
            variant = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, export_actor=actor))
            dest = out_root / f"{it}-{actor}"
            if dest.exists():
                shutil.rmtree(dest)  # our own derived folder, rebuilt from the checkpoint each time
            dest.mkdir(parents=True)
            save_resolved(variant, dest / runs.CONFIG)
            policy_io.export_params(params, variant, env, dest / runs.POLICY, step=it, env_steps=env_steps)
            evaluate_run(dest, stages=stages, controller="policy", engine="mjx")
            for stage in stages:
                with open(dest / "eval" / "policy" / f"stage{stage}_overall.csv") as f:
                    mae = {r["joint"]: float(r["mae_deg_mean"]) for r in csv.DictReader(f)}
                rows.append((it, env_steps, actor, stage, mae))
    print("| iteration | env steps | actor | stage | hip | knee | ankle |")
    print("|---|---|---|---|---|---|---|")
    for it, env_steps, actor, stage, mae in rows:
        print(f"| {it} | {env_steps:,d} | {actor} | {stage} | {mae['hip']:.2f} | {mae['knee']:.2f} | "
              f"{mae['ankle']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
