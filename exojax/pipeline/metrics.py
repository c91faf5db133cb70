"""One `metrics.csv` row per training chunk, from the agent's chunk metrics (no jax import).

Columns (units in the name; MAE in degrees, from the env's `abs_err_<joint>_deg` episode
means over the episodes that finished in the chunk):

chunk, env_steps, iteration, updates, episodes (finished in this chunk), episodes_total,
episode_return (mean return of those episodes), episode_length, reward_mean (per env step),
mae_<joint>_deg for each tracked joint, terminations (physics failures), critic_loss,
actor_loss, q_mean, utd, env_steps_per_s, updates_per_s, wall_s (this chunk, compile
excluded), elapsed_s (training wall time so far, this process and those before it),
compile_s (only in the first row of a training attempt: compiling the chunk, kept out of wall_s).

With train.eval_every > 0, after those: val_mae_<joint>_deg (validation protocol, mean over
its episodes of the per-episode MAE), val_mae_mean_deg (their mean over the joints, what
train.export = "best" minimises) and val_wall_s (the evaluation's wall time, not in
wall_s / elapsed_s); empty on rows without an evaluation.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

HEAD = ("chunk", "env_steps", "iteration", "updates", "episodes", "episodes_total", "episode_return",
        "episode_length", "reward_mean")
TAIL = ("terminations", "critic_loss", "actor_loss", "q_mean", "utd", "env_steps_per_s", "updates_per_s",
        "wall_s", "elapsed_s", "compile_s")


def columns(joints: Sequence[str], validation: bool = False) -> list[str]:
    """The metrics.csv header for these tracked joints (hip, knee, ankle [, <joint>_other]); with the
    validation columns when the run evaluates during training."""
    return [*HEAD, *(f"mae_{j}_deg" for j in joints), *TAIL, *(val_columns(joints) if validation else ())]


def val_columns(joints: Sequence[str]) -> list[str]:
    """The validation columns: val_mae_<joint>_deg per joint, val_mae_mean_deg, val_wall_s."""
    return [*(f"val_mae_{j}_deg" for j in joints), "val_mae_mean_deg", "val_wall_s"]


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def chunk_row(m: dict[str, Any], joints: Sequence[str], *, chunk: int, iterations: int, num_envs: int,
              updates_per_iteration: int, wall_s: float, elapsed_s: float, compile_s: float | None = None
              ) -> dict[str, Any]:
    """The CSV row of one chunk from `ddpg.host_metrics` output (one member's scalars)."""
    row: dict[str, Any] = {
        "chunk": int(chunk), "env_steps": int(m["env_steps"]), "iteration": int(m["iteration"]),
        "updates": int(m["updates"]), "episodes": int(round(_num(m["episodes"]))),
        "episodes_total": int(m["episodes_total"]), "episode_return": _num(m.get("episode/return")),
        "episode_length": _num(m.get("episode/length")), "reward_mean": _num(m["reward_mean"]),
    }
    for j in joints:
        row[f"mae_{j}_deg"] = _num(m.get(f"episode/abs_err_{j}_deg"))
    row.update({
        "terminations": int(round(_num(m["terminations"]))), "critic_loss": _num(m["critic_loss"]),
        "actor_loss": _num(m["actor_loss"]), "q_mean": _num(m["q_mean"]), "utd": _num(m["utd"]),
        "env_steps_per_s": iterations * num_envs / wall_s if wall_s > 0 else math.nan,
        "updates_per_s": iterations * updates_per_iteration / wall_s if wall_s > 0 else math.nan,
        "wall_s": float(wall_s), "elapsed_s": float(elapsed_s),
        "compile_s": None if compile_s is None else float(compile_s),
    })
    return row


def fmt_duration(seconds: float) -> str:
    """H:MM:SS (or M:SS) of a duration."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def progress_line(row: dict[str, Any], joints: Sequence[str], total_env_steps: int, eta_s: float) -> str:
    """One human-readable progress line of a chunk row."""
    mae = "/".join(f"{row[f'mae_{j}_deg']:.2f}" if math.isfinite(row[f"mae_{j}_deg"]) else "-" for j in joints)
    pct = 100.0 * row["env_steps"] / max(total_env_steps, 1)
    return (f"chunk {row['chunk']:>4d}  env steps {row['env_steps']:,d}/{total_env_steps:,d} ({pct:4.1f} %)  "
            f"return {row['episode_return']:9.2f}  MAE {'/'.join(joints)} {mae} deg  "
            f"critic {row['critic_loss']:.3g}  {row['env_steps_per_s']:,.0f} env steps/s  "
            f"{row['updates_per_s']:,.0f} updates/s  ETA {fmt_duration(eta_s)}")
