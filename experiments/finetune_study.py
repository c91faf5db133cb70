"""Gradient fine-tuning of the driver's best DDPG policies: forward cost, gradient health, before / after.

Writes docs/results/finetune/ (each step skips what is already there, so the study resumes):

- `forward/<setting>/`: the source policy of member 0 on 80 Stage 1 episodes (2 repetitions) in
  MJX under the run's model and under the differentiable settings (one solver iteration; plus
  softer contacts; plus no muscles), and in native MuJoCo under the run's model: what each
  setting costs in forward accuracy.
- `diagnose/diagnose.csv`: `exojax finetune --diagnose` of member 0 (NaN share, gradient norms
  and signal-to-noise against the horizon, per model variant).
- `members/<k>/`: the fine-tuned run of member k (config.toml, policy/, finetune.csv, run.json),
  its MJX tables (Stage 1, Stage 2, validation; full protocol) and its native-MuJoCo Stage 1
  tables (`mujoco/`, 2 repetitions); `source_mujoco/` the same native tables of the source policy.
- `summary.csv`: per member, stage and engine, MAE per joint before and after.

    python experiments/finetune_study.py SWEEP [--set finetune.KEY=VALUE ...] [--out FOLDER] [--host-devices N]

`--out` publishes the members and summary elsewhere (another setting's study beside the
published one; `forward/` and `diagnose/` stay in docs/results/finetune/).

SWEEP is the sweep folder of the source policies (members/<k>/ with config.toml and policy/);
the published one is docs/results/learner/expo08_preview16 (its members' MJX tables are the
"before" numbers).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "results" / "finetune"
FORWARD = {  # setting -> (engine, env.model changes)
    "mjx_run": ("mjx", {}),
    "mjx_iter1": ("mjx", {"iterations": 1}),
    "mjx_iter1_soft_contacts": ("mjx", {"iterations": 1, "contact_solref": (0.04, 1.0)}),
    "mjx_iter1_no_muscles": ("mjx", {"iterations": 1, "muscles": False}),
    "mujoco_run": ("mujoco", {}),
}
JOINTS = ("hip", "knee", "ankle")
COLUMNS = ("member", "engine", "stage", "policy", "episodes", *(f"mae_{j}_deg" for j in JOINTS))


def overall(folder: Path, stage: int | str) -> dict[str, str]:
    """`folder`/stage<stage>_overall.csv (or val_overall.csv) as {"episodes": n, "mae_<joint>_deg": mean}."""
    from exojax.tabular import read_csv

    name = "val_overall.csv" if stage == "val" else f"stage{stage}_overall.csv"
    rows = read_csv(folder / name)
    return {"episodes": rows[0]["episodes"], **{f"mae_{r['joint']}_deg": r["mae_deg_mean"] for r in rows}}


def forward(source: Path) -> None:
    """The source policy under each FORWARD setting, 80 Stage 1 episodes."""
    from exojax.eval.run import evaluate
    from exojax.experiment import load_experiment

    cfg = load_experiment(source / "config.toml")
    for name, (engine, changes) in FORWARD.items():
        out = OUT / "forward" / name
        if (out / "stage1_overall.csv").is_file():
            continue
        env = dataclasses.replace(cfg.env, model=dataclasses.replace(cfg.env.model, **changes))
        t0 = time.perf_counter()
        evaluate(env, out, stages=(1,), controller="policy", engine=engine, seed=cfg.eval.seed,
                 scales=cfg.eval.scales, repetitions=2, policy_dir=source / "policy", header={"setting": name})
        print(f"forward {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def finetune_member(member: Path, k: str, overrides: list[str], out: Path) -> Path:
    """Fine-tune, evaluate (MJX full protocol, native Stage 1) and publish member k; returns its folder."""
    from exojax.eval.run import evaluate_run
    from exojax.pipeline.finetune import finetune_run

    dest = out / "members" / k
    # relative to the repository (main() works from there): the tables name the run folder they came from
    work = Path("runs") / "finetune_study" / k
    if out != OUT:
        work = Path("runs") / "finetune_study" / out.name / k
    if not (work / "run.json").is_file():
        shutil.rmtree(work, ignore_errors=True)
        finetune_run(member, work, overrides)
    if not (work / "eval" / "policy" / "val_overall.csv").is_file():
        evaluate_run(work, stages=(1, 2, "val"))
    if not (work / "eval" / "policy-mujoco" / "stage1_overall.csv").is_file():
        evaluate_run(work, stages=(1,), engine="mujoco", repetitions=2)
    if not (work / "source_mujoco" / "policy-mujoco" / "stage1_overall.csv").is_file():
        evaluate_run(member, stages=(1,), engine="mujoco", repetitions=2, out=work / "source_mujoco")
    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    for f in ("config.toml", "finetune.csv", "run.json"):
        shutil.copy2(work / f, dest / f)
    shutil.copytree(work / "policy", dest / "policy")
    for src, sub in ((work / "eval" / "policy", ""), (work / "eval" / "policy-mujoco", "mujoco"),
                     (work / "source_mujoco" / "policy-mujoco", "source_mujoco")):
        (dest / sub).mkdir(parents=True, exist_ok=True)
        for f in sorted(src.iterdir()):
            if f.suffix in (".csv", ".md") and "episodes" not in f.name:
                shutil.copy2(f, dest / sub / f.name)
    return dest


def summary(before: Path, members: list[str], out: Path) -> None:
    """summary.csv: MAE per joint before and after, per member, engine and stage."""
    from exojax.tabular import write_csv

    rows = []
    for k in members:
        after = out / "members" / k
        cases = [("mjx", s, "source", before / "members" / k) for s in (1, 2, "val")]
        cases += [("mjx", s, "finetuned", after) for s in (1, 2, "val")]
        cases += [("mujoco", 1, "source", after / "source_mujoco"), ("mujoco", 1, "finetuned", after / "mujoco")]
        for engine, stage, which, folder in cases:
            r = overall(folder, stage)
            rows.append({"member": k, "engine": engine, "stage": stage, "policy": which, "episodes": r["episodes"],
                         **{f"mae_{j}_deg": r[f"mae_{j}_deg"] for j in JOINTS}})
    write_csv(out / "summary.csv", rows, COLUMNS)


def main() -> None:
    """Run the study's steps that are not done yet."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", type=Path, help="sweep folder of the source runs (members/<k>/config.toml, policy/)")
    p.add_argument("--published", type=Path, default=REPO / "docs" / "results" / "learner" / "expo08_preview16",
                   help="the published sweep whose member tables are the MJX 'before' numbers")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="finetune.* overrides")
    p.add_argument("--steps", default="forward,diagnose,members,summary")
    p.add_argument("--out", type=Path, default=OUT, help="where the members and summary.csv go")
    # One XLA device by default, as the published study ran (the CLI's default is two: other bits, twice the rate).
    p.add_argument("--host-devices", type=int, default=1, help="XLA host devices")
    a = p.parse_args()
    a.sweep, a.published, a.out = a.sweep.resolve(), a.published.resolve(), a.out.resolve()
    os.chdir(REPO)
    from exojax.devices import configure_host_devices

    configure_host_devices(a.host_devices)
    from exojax.pipeline.finetune import diagnose_run

    steps = set(a.steps.split(","))
    members = sorted(d.name for d in (a.sweep / "members").iterdir() if (d / "policy" / "manifest.json").is_file())
    if not members:
        raise SystemExit(f"{a.sweep / 'members'}: no member with a policy/")
    if "forward" in steps:
        forward(a.sweep / "members" / members[0])
    if "diagnose" in steps and not (OUT / "diagnose" / "diagnose.csv").is_file():
        shutil.rmtree(OUT / "diagnose", ignore_errors=True)
        diagnose_run(a.sweep / "members" / members[0], OUT / "diagnose", list(a.set), (1, 2, 4, 8, 16, 32))
    if "members" in steps:
        for k in members:
            finetune_member(a.sweep / "members" / k, k, list(a.set), a.out.resolve())
    if "summary" in steps:
        summary(a.published, members, a.out.resolve())


if __name__ == "__main__":
    main()
