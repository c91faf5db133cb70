"""Collect the fine-tune selection trials into docs/results/finetune/selection/ (tables) and selection.csv.

Each trial is one `exojax finetune` of `docs/results/learner/preview16_single_2dev`'s run (seed 0)
evaluated with `exojax evaluate DIR --stage 1,val --repetitions 2 --out EVAL` (80 Stage 1 and 128
validation episodes; the source policy the same way). Arguments: NAME=EVAL_FOLDER[=RUN_FOLDER] per
trial (RUN_FOLDER: the fine-tuned run, for its finetune.csv and run.json). Trials already in
selection.csv and not named again keep their rows.

    python experiments/finetune_selection.py source=runs/ev/src0 lr3e-5=runs/ev/ft0a=runs/ft_s0_a ...
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from exojax.tabular import read_csv, write_csv

OUT = Path(__file__).resolve().parents[1] / "docs" / "results" / "finetune" / "selection"
JOINTS = ("hip", "knee", "ankle")


def main(argv: list[str]) -> None:
    """Copy each trial's overall tables and write selection.csv."""
    table = OUT.parent / "selection.csv"
    rows = read_csv(table) if table.is_file() else []
    for arg in argv:
        name, ev, *run = arg.split("=")
        dest = OUT / name
        dest.mkdir(parents=True, exist_ok=True)
        for f in ("stage1_overall.csv", "val_overall.csv"):
            shutil.copy2(Path(ev) / "policy" / f, dest / f)
        for f in ("finetune.csv", "run.json", "config.toml"):
            if run and (Path(run[0]) / f).is_file():
                shutil.copy2(Path(run[0]) / f, dest / f)
        row = {"trial": name}
        for stage in ("stage1", "val"):
            for r in read_csv(dest / f"{stage}_overall.csv"):
                row[f"{stage}_{r['joint']}_deg"] = r["mae_deg_mean"]
                row[f"{stage}_episodes"] = r["episodes"]
        rows = [r for r in rows if r["trial"] != name] + [row]
    cols = ["trial"] + [f"{s}_{j}_deg" for s in ("stage1", "val") for j in JOINTS] + ["stage1_episodes", "val_episodes"]
    write_csv(table, rows, cols)


if __name__ == "__main__":
    main(sys.argv[1:])
