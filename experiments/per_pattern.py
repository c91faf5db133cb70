"""Stage MAE per pattern (and optionally per scale) of published or run evaluation folders.

The per-pattern figures in docs/results/README.md come from here:

    python experiments/per_pattern.py docs/results/torque docs/results/baselines/pd [--stage 2] [--by-scale]
"""

from __future__ import annotations

import argparse
import csv
import statistics
from collections import defaultdict
from pathlib import Path

from exojax.gait import JOINTS


def main() -> None:
    """Print one table per folder: pattern (x scale) -> mean MAE per joint (deg), and the worst episode."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folders", type=Path, nargs="+", help="folders holding stage<N>_episodes.csv")
    p.add_argument("--stage", type=int, default=2)
    p.add_argument("--by-scale", action="store_true", help="one row per pattern and scale")
    a = p.parse_args()
    for folder in a.folders:
        path = folder / f"stage{a.stage}_episodes.csv"
        if not path.is_file():
            raise SystemExit(f"{path} does not exist")
        groups: dict[tuple[str, str], list[list[float]]] = defaultdict(list)
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                key = (row["pattern"], f"{float(row['scale']):.1f}" if a.by_scale else "all")
                groups[key].append([float(row[f"mae_{j}_deg"]) for j in JOINTS])
        print(f"{path}")
        print("| pattern | scale | " + " | ".join(JOINTS) + " | worst ankle |")
        print("|---|---|" + "---|" * (len(JOINTS) + 1))
        for (pattern, scale), rows in sorted(groups.items()):
            means = " | ".join(f"{statistics.mean(r[i] for r in rows):.2f}" for i in range(len(JOINTS)))
            print(f"| {pattern} | {scale} | {means} | {max(r[2] for r in rows):.2f} |")
        print()


if __name__ == "__main__":
    main()
