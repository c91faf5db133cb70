"""Tables shaped like the paper's: MAE per joint (degrees), mean and SD over episodes.

Every table is a list of rows (dicts) written both as CSV and as Markdown. The SD is the
sample standard deviation over episodes (ddof = 1; 0 for a single episode). `safety`: the
exo's safety and interaction metrics per joint (`exojax.eval.rollout.SAFETY`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exojax import tabular
from exojax.gait import JOINTS


def _stats(values: np.ndarray) -> tuple[float, float]:
    values = np.asarray(values, np.float64)
    sd = float(values.std(ddof=1)) if len(values) > 1 else 0.0
    return float(values.mean()), sd


def overall(episodes: Sequence[dict], joints: Sequence[str] = JOINTS) -> list[dict]:
    """One row per joint: mean and SD of the per-episode MAE."""
    rows = []
    for j in joints:
        m, s = _stats([e[f"mae_{j}_deg"] for e in episodes])
        rows.append({"joint": j, "mae_deg_mean": m, "mae_deg_sd": s, "episodes": len(episodes)})
    return rows


def safety(episodes: Sequence[dict], joints: Sequence[str] = JOINTS) -> list[dict]:
    """One row per joint: per-episode safety metrics as means over episodes (peaks also as the
    largest episode's), shares of steps in percent, and the user's mean |torque| (interaction)."""
    rows = []
    for j in joints:
        col = lambda name, j=j: np.asarray([e[f"{name}_{j}"] for e in episodes], np.float64)  # noqa: E731
        rows.append({
            "joint": j,
            "exo_torque_peak_nm_mean": float(col("exo_torque_peak").mean()),
            "exo_torque_peak_nm_max": float(col("exo_torque_peak").max()),
            "exo_torque_rate_rms_nm_s_mean": float(col("exo_torque_rate_rms").mean()),
            "exo_power_peak_w_mean": float(col("exo_power_peak").mean()),
            "exo_power_peak_w_max": float(col("exo_power_peak").max()),
            "at_torque_limit_pct_mean": float(100.0 * col("at_torque_limit_share").mean()),
            "at_joint_limit_pct_mean": float(100.0 * col("at_joint_limit_share").mean()),
            "user_torque_abs_nm_mean": float(np.mean([e[f"user_torque_{j}_mean_abs"] for e in episodes]))
            if f"user_torque_{j}_mean_abs" in episodes[0] else float("nan"),
            "episodes": len(episodes),
        })
    return rows


def grouped(episodes: Sequence[dict], key: str, joints: Sequence[str] = JOINTS) -> list[dict]:
    """One row per (group, joint), groups in first-seen order (the protocol's order)."""
    groups: dict = {}
    for e in episodes:
        groups.setdefault(e[key], []).append(e)
    rows = []
    for g, members in groups.items():
        for r in overall(members, joints):
            rows.append({key: g, **r})
    return rows


def _cell4(v: object) -> str:
    return f"{v:.4f}" if isinstance(v, float) else "" if v is None else str(v)


def write_csv(path: Path, rows: list[dict]) -> None:
    """Write rows (same keys each) as CSV; floats with 4 decimals."""
    if not rows:
        raise ValueError(f"{path}: no episodes to tabulate")
    path.parent.mkdir(parents=True, exist_ok=True)
    tabular.write_csv(path, rows, list(rows[0]), cell=_cell4)


def markdown(rows: list[dict], title: str | None = None) -> str:
    """Rows as a Markdown table (floats with 2 decimals, degrees)."""
    if not rows:
        raise ValueError(f"no episodes to tabulate{' for ' + title if title else ''}")
    cols = list(rows[0])
    lines = [f"### {title}", ""] if title else []
    lines += tabular.markdown_table(cols, ([f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols]
                                           for r in rows))
    return "\n".join(lines) + "\n"


def pivot_by_joint(rows: list[dict], key: str) -> list[dict]:
    """(group, joint) rows -> one row per group with `hip`, `knee`, `ankle` = "mean +- sd"."""
    out: dict = {}
    for r in rows:
        out.setdefault(r[key], {key: r[key]})[r["joint"]] = f"{r['mae_deg_mean']:.2f} ± {r['mae_deg_sd']:.2f}"
    return list(out.values())
