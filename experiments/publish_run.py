"""Copy a finished run's results into `docs/results/<name>/` for the README.

Copies the resolved config, metrics.csv, the exported policy and the evaluation tables and
figures of one controller, and writes `run_info.json` (env steps, updates, UTD, training
and compile time, rates, hardware) from the run's own run.json and metrics.csv. Refuses
to replace an existing `docs/results/<name>/` unless --force is given. An ensemble folder
(`exojax ensemble`: config.toml + policy/, no training of its own) is published without
metrics and run_info; its policy manifest names the member runs.

    python experiments/publish_run.py runs/default default [--controller policy] [--force]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
from pathlib import Path

from exojax.pipeline.runs import ATTEMPTS, read_run_json
from exojax.policy import ENSEMBLE_FORMAT

ROOT = Path(__file__).resolve().parents[1]


def _hardware(info: dict) -> str:
    """The training machine as run.json recorded it (older runs: this machine, said so)."""
    host = info.get("host")
    where = "" if host else " (read on the publishing machine)"
    host = host or {"cpus": os.cpu_count(), "machine": platform.machine()}
    return f"{host['cpus']}-core {host['machine']} CPU, {info.get('devices')} XLA host devices{where}"


def _is_ensemble(run: Path) -> bool:
    man = run / "policy" / "manifest.json"
    return man.is_file() and json.loads(man.read_text()).get("format") == ENSEMBLE_FORMAT


def fresh_output(name: str, force: bool) -> Path:
    """An empty docs/results/NAME; an existing one is replaced only with force."""
    out = ROOT / "docs" / "results" / name
    if out.exists():
        if not force:
            raise SystemExit(f"{out} exists; pass --force to replace it")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def main() -> None:
    """Publish RUN as docs/results/NAME."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("name")
    p.add_argument("--controller", default="policy", help="which eval/<controller>/ folder to copy")
    p.add_argument("--force", action="store_true")
    a = p.parse_args()
    run = a.run
    ev = run / "eval" / a.controller
    if _is_ensemble(run):
        for need in (run / "config.toml", ev):
            if not need.exists():
                raise SystemExit(f"{need} does not exist: is {run} an evaluated ensemble?")
        out = fresh_output(a.name, a.force)
        shutil.copy2(run / "config.toml", out / "config.toml")
        shutil.copytree(run / "policy", out / "policy")
        for f in sorted(ev.iterdir()):
            if f.is_file():
                shutil.copy2(f, out / f.name)
        print(f"published ensemble {run} -> {out}")
        return
    for need in (run / "config.toml", run / "run.json", run / "metrics.csv", ev):
        if not need.exists():
            raise SystemExit(f"{need} does not exist: is {run} a finished, evaluated run?")
    out = fresh_output(a.name, a.force)
    for f in ("config.toml", "metrics.csv", "run.json"):
        shutil.copy2(run / f, out / f)
    if (run / "policy").exists():
        shutil.copytree(run / "policy", out / "policy")
    for f in sorted(ev.iterdir()):
        if f.is_file():
            shutil.copy2(f, out / f.name)

    info = read_run_json(run)  # also an older run.json
    with (run / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise SystemExit(f"{run / 'metrics.csv'} has no rows: the run never finished a chunk")
    last = rows[-1]
    attempts = info.get(ATTEMPTS, [])
    train_s = sum(float(a.get("train_s") or 0.0) for a in attempts)
    compile_s = sum(float(a.get("init_compile_s") or 0.0) + float(a.get("chunk_compile_s") or 0.0) for a in attempts)
    env_steps, updates = int(float(last["env_steps"])), int(float(last["updates"]))
    summary = {
        "env_steps": env_steps,
        "updates": updates,
        "utd": last["utd"],
        "train_s": train_s,
        "compile_s": compile_s,
        "env_steps_per_s": env_steps / train_s if train_s else float("nan"),
        "updates_per_s": updates / train_s if train_s else float("nan"),
        "hardware": _hardware(info),
    }
    (out / "run_info.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"published {run} -> {out}")


if __name__ == "__main__":
    main()
