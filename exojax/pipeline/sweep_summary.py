"""`exojax sweep`'s tables: summary.csv / summary.md (per grid point, source and joint: mean and SD
across seeds of the MAE in degrees) and members.csv (one row per member). No jax import here.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from exojax.pipeline import runs
from exojax.tabular import markdown_table

SUMMARY_COLUMNS = ("source", "joint", "seeds", "mae_deg_mean", "mae_deg_sd")


def summarize(members: Sequence[dict[str, Any]], grid_names: Sequence[str]) -> list[dict[str, Any]]:
    """Per grid point x source (train / stage1 / stage2 / val) x joint: mean and SD (ddof 1) across seeds.

    members: dicts with "point", "hparams" and "mae" = {source: {joint: MAE deg}}.
    """
    import numpy as np

    rows = []
    points: dict[int, list[dict[str, Any]]] = {}
    for m in members:
        points.setdefault(m["point"], []).append(m)
    for _, group in sorted(points.items()):
        sources: list[str] = []
        for m in group:
            sources += [s for s in m["mae"] if s not in sources]
        for src in sources:
            joints: list[str] = []
            for m in group:
                joints += [j for j in m["mae"].get(src, {}) if j not in joints]
            for j in joints:
                vals = np.asarray([m["mae"][src][j] for m in group if j in m["mae"].get(src, {})], np.float64)
                vals = vals[np.isfinite(vals)]
                row = {k: group[0]["hparams"][k] for k in grid_names}
                row.update({"source": src, "joint": j, "seeds": int(vals.size),
                            "mae_deg_mean": float(vals.mean()) if vals.size else math.nan,
                            "mae_deg_sd": float(vals.std(ddof=1)) if vals.size > 1 else (0.0 if vals.size else
                                                                                      math.nan)})
                rows.append(row)
    return rows


def summary_markdown(rows: Sequence[dict[str, Any]], grid_names: Sequence[str], title: str) -> str:
    """Summary rows as Markdown: one line per grid point x source, one column per joint ("mean ± SD")."""
    table: dict[tuple, dict[str, Any]] = {}
    joints: list[str] = []
    for r in rows:
        key = tuple(r[k] for k in grid_names) + (r["source"],)
        line = table.setdefault(key, {**{k: r[k] for k in grid_names}, "source": r["source"], "seeds": r["seeds"]})
        mean, sd = float(r["mae_deg_mean"]), float(r["mae_deg_sd"])
        line[r["joint"]] = ("-" if not math.isfinite(mean) else f"{mean:.2f}" if not math.isfinite(sd) else
                            f"{mean:.2f} ± {sd:.2f}")
        if r["joint"] not in joints:
            joints.append(r["joint"])
    cols = [*grid_names, "source", "seeds", *joints]
    lines = [f"# {title}", "", "MAE per joint in degrees: mean ± SD across seeds (source train = the last "
             "chunk's training episodes; stage1 / stage2 = the evaluation protocol, deterministic policy; "
             "ensemble_stage<s> = all members' mean action, one policy).", ""]
    lines += markdown_table(cols, ([_grid_cell(line.get(c, "-")) for c in cols] for line in table.values()))
    return "\n".join(lines) + "\n"


def _grid_cell(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def member_rows(results: Sequence[dict[str, Any]], grid_names: Sequence[str]) -> tuple[list[dict[str, Any]], list[str]]:
    """(rows, columns) of members.csv: member, seed, grid values, final return, <source>_mae_<joint>_deg."""
    rows, cols = [], ["member", "seed", *grid_names, "final_return"]
    for r in results:
        row = {"member": r["member"], "seed": r["seed"], **r["hparams"], "final_return": r["final_return"]}
        for src, per in r["mae"].items():
            for j, v in per.items():
                row[f"{src}_mae_{j}_deg"] = v
                if f"{src}_mae_{j}_deg" not in cols:
                    cols.append(f"{src}_mae_{j}_deg")
        rows.append(row)
    return rows, cols


def write_tables(out: Path, rows: Sequence[dict[str, Any]], results: Sequence[dict[str, Any]],
                 grid_names: Sequence[str], title: str) -> list[Path]:
    """Write summary.csv, summary.md and members.csv into the sweep folder; their paths."""
    paths = [out / "summary.csv", out / "summary.md", out / "members.csv"]
    runs.write_csv(paths[0], rows, [*grid_names, *SUMMARY_COLUMNS])
    paths[1].write_text(summary_markdown(rows, grid_names, title))
    runs.write_csv(paths[2], *member_rows(results, grid_names))
    return paths
