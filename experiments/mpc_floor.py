"""Paired comparison of two evaluations on the same episodes: per stage and joint, the mean MAE
difference (B - A) with its standard error over episodes, and in how many episodes B is lower.

    python experiments/mpc_floor.py docs/results/driver/mpc_floor/pd docs/results/driver/mpc_floor/mpc \
        --out docs/results/driver/mpc_floor/paired.csv

Both folders must hold the same protocol (`exojax evaluate ... --repetitions 1`): the episodes are
matched row by row and checked by pattern, scale and user.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from pathlib import Path

JOINTS = ("hip", "knee", "ankle")
MATCH = ("pattern", "scale", "baseline", "kp", "kd", "user_torque_limit")


def paired_rows(a: Path, b: Path) -> list[dict]:
    """One row per stage present in both folders and joint."""
    rows = []
    for prefix in ("stage1", "val", "stage2"):
        fa, fb = a / f"{prefix}_episodes.csv", b / f"{prefix}_episodes.csv"
        if not (fa.is_file() and fb.is_file()):
            continue
        ea, eb = list(csv.DictReader(fa.open())), list(csv.DictReader(fb.open()))
        keys = [k for k in MATCH if ea and k in ea[0]]
        if [[r[k] for k in keys] for r in ea] != [[r[k] for k in keys] for r in eb]:
            raise SystemExit(f"{fa} and {fb} hold different episodes ({', '.join(keys)} differ)")
        for j in JOINTS:
            d = [float(y[f"mae_{j}_deg"]) - float(x[f"mae_{j}_deg"]) for x, y in zip(ea, eb)]
            rows.append({"stage": prefix, "joint": j, "episodes": len(d),
                         "mae_a_deg": statistics.mean(float(x[f"mae_{j}_deg"]) for x in ea),
                         "mae_b_deg": statistics.mean(float(y[f"mae_{j}_deg"]) for y in eb),
                         "diff_deg": statistics.mean(d), "diff_se_deg": statistics.stdev(d) / math.sqrt(len(d)),
                         "b_lower_episodes": sum(v < 0 for v in d)})
    return rows


def main() -> None:
    """Write the paired table (refuses to overwrite)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path, help="evaluation folder A (e.g. pd)")
    p.add_argument("b", type=Path, help="evaluation folder B (e.g. mpc)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; choose another --out (results are never overwritten)")
    rows = paired_rows(args.a, args.b)
    if not rows:
        raise SystemExit(f"no stage evaluated in both {args.a} and {args.b}")
    from exojax.eval.tables import write_csv

    write_csv(args.out, rows)
    for r in rows:
        print(f"{r['stage']:>6} {r['joint']:>5}: {r['mae_a_deg']:.3f} -> {r['mae_b_deg']:.3f} deg, diff "
              f"{r['diff_deg']:+.3f} ± {r['diff_se_deg']:.3f} (SE), lower in {r['b_lower_episodes']}/{r['episodes']}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
