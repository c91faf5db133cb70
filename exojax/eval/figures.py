"""PNG figures of an evaluation (matplotlib, Agg backend), in the spirit of the paper's Figs 6-13.

- `training_reward`: mean episode return and MAE per joint per chunk over training (DIR/metrics.csv).
- `validation_curve`: validation MAE per joint during training (`train.eval_every`), against
  env steps and against training wall time.
- `tracking`: desired vs tracked angle over the gait cycle, one row per pattern (speed
  class), one column per joint, a few desired scales (Figs 7, 11).
- `boxplots`: per-episode MAE per joint grouped by speed class, baseline subject, desired
  scale or baseline scale (Figs 8-10, 12-13).
- `robust`: MAE against level, one panel per condition of the robustness grid.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from exojax.gait import JOINTS

JOINT_TITLES = {"hip": "hip flexion", "knee": "knee flexion", "ankle": "ankle dorsiflexion"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _mae_columns(columns: list[str]) -> dict[str, list[tuple[str, str]]]:
    """joint -> [(label, column)] of every `[<prefix>_]mae_<joint>_deg` column: the training MAE
    (no prefix) first, then any other source (e.g. validation columns), whatever their prefix."""
    out: dict[str, list[tuple[str, str]]] = {}
    for c in columns:
        m = re.fullmatch(r"(?:(.+)_)?mae_(.+)_deg", c)
        if m:
            out.setdefault(m.group(2), []).append((m.group(1) or "training", c))
    return {j: sorted(v, key=lambda lc: lc[0] != "training") for j, v in out.items()}
def validation_curve(rows, joints, out: Path, *, chosen_env_steps: int | None = None) -> Path | None:
    """Validation MAE per joint vs env steps (left) and vs training wall time (right) from metrics rows
    (dicts with env_steps, elapsed_s, val_mae_<joint>_deg); None when no row holds an evaluation.

    chosen_env_steps: the exported (best) evaluation, marked on the left panel.
    """
    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    keys = [f"val_mae_{j}_deg" for j in joints]
    pts = [r for r in rows if all(math.isfinite(num(r.get(k))) for k in keys)]
    if not pts:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, x_key, label in ((axes[0], "env_steps", "env steps"),
                             (axes[1], "elapsed_s", "training wall time (s; compile and evaluation excluded)")):
        x = np.asarray([num(r.get(x_key)) for r in pts])
        for j, k in zip(joints, keys):
            ax.plot(x, [num(r[k]) for r in pts], marker="o", ms=3, lw=1.2,
                    label=JOINT_TITLES.get(j, j.replace("_other", " (other leg)")))
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    if chosen_env_steps is not None:
        axes[0].axvline(chosen_env_steps, color="k", lw=0.8, ls="--", label="exported (best)")
    axes[0].set_ylabel("validation MAE (deg)")
    axes[0].legend(fontsize=8)
    fig.suptitle("Validation MAE during training (mean over the validation episodes)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def training_reward(metrics_csv: Path, out: Path) -> Path | None:
    """Episode return and MAE per joint vs episodes from a run's metrics.csv; None if absent or empty.

    Top: mean episode return per chunk. Bottom: the episode-mean tracking error of every
    `mae_<joint>_deg` column (solid), and of any `<source>_mae_<joint>_deg` column (dashed, same
    colour per joint), in degrees; chunks in which no episode finished are gaps.
    """
    if not metrics_csv.is_file():
        return None
    with metrics_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    y_key = next((k for k in ("episode_return", "episode_reward_mean") if rows and k in rows[0]), None)
    x_key = next((k for k in ("episodes_total", "episodes", "env_steps") if rows and k in rows[0]), None)
    if y_key is None or x_key is None:
        return None

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    x = np.asarray([num(r[x_key]) for r in rows])
    y = np.asarray([num(r[y_key]) for r in rows])
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return None
    finite = lambda col: any(math.isfinite(num(r[col])) for r in rows)  # noqa: E731
    maes = {j: kept for j, series in _mae_columns(list(rows[0])).items()
            if (kept := [(lab, c) for lab, c in series if finite(c)])}
    plt = _plt()
    fig, axes = plt.subplots(2 if maes else 1, 1, figsize=(6, 6 if maes else 3.5), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.plot(x[ok], y[ok], lw=1.2)
    ax.set_ylabel("mean episode return")
    ax.set_title("Reward per episode during training")
    ax.grid(alpha=0.3)
    if maes:
        ax = axes[1, 0]
        colors = plt.cm.tab10(np.arange(len(maes)) % 10)
        for color, (joint, series) in zip(colors, maes.items()):
            for label, col in series:
                v = np.asarray([num(r[col]) for r in rows])
                fin = np.isfinite(x) & np.isfinite(v)
                name = joint if label == "training" else f"{joint} ({label})"
                ax.plot(x[fin], v[fin], "-" if label == "training" else "--", color=color, lw=1.1,
                        label=name)
        ax.set_ylabel("MAE per episode, deg")
        ax.set_title("Tracking error per joint during training")
        ax.legend(fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("episodes" if x_key.startswith("episodes") else "env steps")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def tracking(rows: list[dict], angle_deg: np.ndarray, goal_deg: np.ndarray, out: Path, *, title: str,
             scales: tuple[float, ...] | None = None) -> Path:
    """Desired (dashed) vs tracked (solid) angles of repetition 0, a few scales; one row per speed
    class (its first pattern in protocol order), one column per joint."""
    plt = _plt()
    first: dict[str, str] = {}
    for r in rows:
        first.setdefault(r["speed_class"], r["pattern"])
    patterns = list(first.values())
    all_scales = sorted({float(r["scale"]) for r in rows})
    if scales is None:
        scales = tuple(all_scales[i] for i in sorted({0, len(all_scales) // 2, len(all_scales) - 1}))
    colors = plt.cm.viridis(np.linspace(0.0, 0.9, len(scales)))
    fig, axes = plt.subplots(len(patterns), 3, figsize=(11, 2.3 * len(patterns) + 0.6), squeeze=False, sharex=True)
    for pi, pat in enumerate(patterns):
        for si, s in enumerate(scales):
            idx = [i for i, r in enumerate(rows) if r["pattern"] == pat and abs(float(r["scale"]) - s) < 1e-6]
            if not idx:
                continue
            i = idx[0]
            n = int(np.sum(np.isfinite(angle_deg[i, :, 0])))
            pct = np.linspace(0.0, 100.0, n)
            for j in range(3):
                ax = axes[pi, j]
                ax.plot(pct, goal_deg[i, :n, j], "--", color=colors[si], lw=1.0)
                ax.plot(pct, angle_deg[i, :n, j], "-", color=colors[si], lw=1.2, label=f"x{s:g}")
        speed = next(r["speed_class"] for r in rows if r["pattern"] == pat)
        axes[pi, 0].set_ylabel(f"{pat}\n({speed}), deg", fontsize=8)
    for j, name in enumerate(JOINTS):
        axes[0, j].set_title(JOINT_TITLES[name])
        axes[-1, j].set_xlabel("% gait cycle")
    axes[0, 2].legend(fontsize=7, title="scale (solid tracked,\ndashed desired)", title_fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def boxplot(episodes: list[dict], key: str, out: Path, *, title: str, xlabel: str) -> Path:
    """Box plot of per-episode MAE per joint, one box per value of `key` (protocol order)."""
    plt = _plt()
    groups = list(dict.fromkeys(e[key] for e in episodes))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), squeeze=False)
    for j, name in enumerate(JOINTS):
        ax = axes[0, j]
        data = [[e[f"mae_{name}_deg"] for e in episodes if e[key] == g] for g in groups]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(groups) + 1))
        ax.set_xticklabels([f"{g:g}" if isinstance(g, float) else str(g) for g in groups], rotation=45,
                           ha="right", fontsize=8)
        ax.set_title(JOINT_TITLES[name])
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("MAE per episode, deg")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def robust(rows: list[dict], units: dict[str, str], out: Path, *, title: str) -> Path:
    """MAE (mean ± SD over episodes) against level per joint, one panel per condition (rows of
    robust_overall.csv, conditions in first-seen order; `units` labels each condition's axis)."""
    plt = _plt()
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    cols = min(4, len(conditions))
    n_rows = -(-len(conditions) // cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(3.4 * cols, 2.7 * n_rows + 0.6), squeeze=False)
    for k, cond in enumerate(conditions):
        ax = axes[k // cols, k % cols]
        for name in JOINTS:
            mine = [r for r in rows if r["condition"] == cond and r["joint"] == name]
            x = np.asarray([float(r["level"]) for r in mine])
            y = np.asarray([float(r["mae_deg_mean"]) for r in mine])
            sd = np.asarray([float(r["mae_deg_sd"]) for r in mine])
            ax.errorbar(x, y, yerr=sd, marker="o", ms=3, lw=1.2, capsize=2, label=name)
        ax.set_title(cond, fontsize=9)
        ax.set_xlabel(units.get(cond, ""), fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for k in range(len(conditions), n_rows * cols):
        axes[k // cols, k % cols].axis("off")
    for r in range(n_rows):
        axes[r, 0].set_ylabel("MAE, deg", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
