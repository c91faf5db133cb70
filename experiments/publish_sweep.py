"""Copy a finished `exojax sweep` folder's tables into `docs/results/<name>/` for the README.

Copies the sweep's summary.{csv,md}, members.csv and sweep.toml, and per member its
config.toml, metrics.csv and the evaluation tables (CSV and Markdown, no figures or
checkpoints: the repository keeps numbers, not weights, for sweep members, unless
--policies copies each member's exported `policy/` too). Refuses to replace an existing
folder unless --force is given.

    python experiments/publish_sweep.py runs/torque_seeds torque_seeds [--policies] [--force]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from publish_run import fresh_output  # experiments/ is on sys.path when run as a script


def main() -> None:
    """Publish SWEEP as docs/results/NAME."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", type=Path)
    p.add_argument("name")
    p.add_argument("--controller", default="policy")
    p.add_argument("--policies", action="store_true", help="also copy each member's policy/ (actor.npz + manifest)")
    p.add_argument("--force", action="store_true")
    a = p.parse_args()
    members = sorted((a.sweep / "members").glob("*"), key=lambda d: int(d.name) if d.name.isdigit() else -1)
    needs = [a.sweep / "summary.csv", a.sweep / "members.csv", *[m / "eval" / a.controller for m in members]]
    for need in needs + ([m / "policy" for m in members] if a.policies else []):
        if not need.exists():
            raise SystemExit(f"{need} does not exist: is {a.sweep} a finished, evaluated sweep?")
    if not members:
        raise SystemExit(f"{a.sweep / 'members'} holds no members")
    out = fresh_output(a.name, a.force)
    for f in ("summary.csv", "summary.md", "members.csv", "sweep.toml", "run.json"):
        if (a.sweep / f).exists():
            shutil.copy2(a.sweep / f, out / f)
    for m in members:
        dest = out / "members" / m.name
        dest.mkdir(parents=True)
        for f in ("config.toml", "metrics.csv"):
            shutil.copy2(m / f, dest / f)
        for f in sorted((m / "eval" / a.controller).iterdir()):
            if f.suffix in (".csv", ".md"):
                shutil.copy2(f, dest / f.name)
        if a.policies:
            shutil.copytree(m / "policy", dest / "policy")
    print(f"published {a.sweep} ({len(members)} members) -> {out}")


if __name__ == "__main__":
    main()
