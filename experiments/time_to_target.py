"""When does a run reach another run's final validation MAE? Wall clock, from the run folders.

Reads each run's `train.log` (its timestamped "validation at env step N ... MAE hip/knee/ankle
h/k/a deg" lines, written every `train.eval_every` env steps on one small fixed protocol) and
`time.txt` (the whole command's wall clock as `/usr/bin/time -v` printed it: compile, training,
validation, the final evaluations). The reference's final validation MAE is the target; for
the candidate it reports the first validation point at or below the target on every joint and
the seconds from the candidate's first log line to that point.

    python experiments/time_to_target.py docs/results/default docs/results/learner/torque_timed \\
        --out docs/results/learner/time_to_target.csv
"""

from __future__ import annotations

import argparse
import csv
import re
from datetime import datetime
from pathlib import Path

from exojax.gait import JOINTS

VAL = re.compile(r"^(\S+ \S+)\s+validation at env step ([\d,]+) .*MAE hip/knee/ankle ([\d.]+)/([\d.]+)/([\d.]+) deg")
STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d)")
WALL = re.compile(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)")


def _seconds(clock: str) -> float:
    """'7:11.07' or '1:02:03' -> seconds."""
    parts = [float(p) for p in clock.split(":")]
    return sum(p * 60**i for i, p in enumerate(reversed(parts)))


def read_run(run: Path) -> dict:
    """Validation points (env step, seconds from the first log line, MAE per joint) and the whole wall time."""
    log = run / "train.log"
    lines = log.read_text().splitlines()
    first = STAMP.match(lines[0]) if lines else None
    if first is None:
        raise SystemExit(f"{log}: no timestamped first line")
    t0 = datetime.fromisoformat(first.group(1))
    points = []
    for line in lines:
        m = VAL.match(line)
        if m:
            t = (datetime.fromisoformat(m.group(1)) - t0).total_seconds()
            points.append((int(m.group(2).replace(",", "")), t, dict(zip(JOINTS, map(float, m.groups()[2:])))))
    if not points:
        raise SystemExit(f"{log}: no validation lines (train.eval_every = 0?)")
    timed = run / "time.txt"
    wall = WALL.search(timed.read_text()) if timed.is_file() else None
    if wall is None:
        raise SystemExit(f"{timed}: no '/usr/bin/time -v' wall clock line")
    return {"points": points, "whole_s": _seconds(wall.group(1))}


def main(argv: list[str] | None = None) -> int:
    """Print and write the candidate's time to the reference's final validation MAE."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("candidate", type=Path)
    p.add_argument("reference", type=Path)
    p.add_argument("--out", type=Path, required=True, help="CSV to write")
    a = p.parse_args(argv)
    cand, ref = read_run(a.candidate), read_run(a.reference)
    end = ref["points"][-1]  # (env steps, seconds, MAE per joint) of the reference's last validation
    target = end[2]
    hit = next(((s, t, m) for s, t, m in cand["points"] if all(m[j] <= target[j] for j in JOINTS)), None)
    rows = [{"run": str(a.reference), "role": "reference", "whole_run_s": ref["whole_s"], "env_steps": end[0],
             "at_s": end[1], **{f"val_{j}_deg": target[j] for j in JOINTS}}]
    if hit is not None:
        rows.append({"run": str(a.candidate), "role": "candidate, first point at or below the target",
                     "whole_run_s": cand["whole_s"], "env_steps": hit[0], "at_s": hit[1],
                     **{f"val_{j}_deg": hit[2][j] for j in JOINTS}})
    last = cand["points"][-1]
    rows.append({"run": str(a.candidate), "role": "candidate, final", "whole_run_s": cand["whole_s"],
                 "env_steps": last[0], "at_s": last[1], **{f"val_{j}_deg": last[2][j] for j in JOINTS}})
    with a.out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        mae = " / ".join(f"{r[f'val_{j}_deg']:.2f}" for j in JOINTS)
        print(f"{r['role']:48s} {r['env_steps']:>9,} env steps at {r['at_s']:6.0f} s "
              f"(whole run {r['whole_run_s']:.0f} s): {mae}")
    if hit is None:
        print("the candidate never reaches the reference's final validation MAE on every joint")
    else:
        print(f"ratio: {hit[1] / ref['whole_s']:.2f} of the reference's whole run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
