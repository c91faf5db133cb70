"""Validation during training (`train.eval_every`): when to evaluate, the metrics fields, the best actor.

Between chunks the host asks `due`; when due, `evaluate` runs the compiled validation protocol
(`exojax.eval.validation.Validator`) on the actor that would be exported now, and returns the
row's `val_*` fields. With `train.export = "best"` the params of the evaluation with the
lowest mean validation MAE over the tracked joints are kept (host numpy, ties keep the
earlier) and saved in every checkpoint (`checkpoint_args`), so a resumed run keeps them and
exporting the best needs no re-run. All decisions depend only on env-step counts and on the
params, never on wall time: a resumed run evaluates at the same points with the same numbers.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

VAL_CURVE = "val_curve.png"


class TrainingValidation:
    """The validation state of one run (or one sweep member): its evaluations and best params."""

    def __init__(self, cfg: Any, env: Any, validator: Any) -> None:
        """cfg: the run's ExperimentConfig; env: its training env (for the policy manifest);
        validator: an `exojax.eval.validation.Validator` (one compiled program, shared by sweep members)."""
        from exojax.experiment import tracked_joints

        self.cfg, self.env, self.validator = cfg, env, validator
        self.every = int(cfg.train.eval_every)
        self.joints = tracked_joints(cfg.env)
        self.keep_best = cfg.train.export == "best"
        self.best: dict[str, Any] | None = None  # iteration, env_steps, val_mae_mean_deg, val_mae_deg, params

    def due(self, env_steps_before: int, env_steps_after: int, *, final: bool) -> bool:
        """True after a chunk that reached a multiple of eval_every, and after the last chunk of training."""
        return final or env_steps_after // self.every > env_steps_before // self.every

    def evaluate(self, params: Any, *, iteration: int, env_steps: int) -> dict[str, Any]:
        """Run the protocol on `params` (one run's unreplicated ddpg.Params); the row's val_* fields."""
        from exojax.pipeline import policy_io

        t0 = time.perf_counter()
        pol = policy_io.policy_of(params, self.cfg, self.env, step=iteration, env_steps=env_steps)
        mae = self.validator(pol)
        mean = float(np.mean([mae[j] for j in self.joints]))
        if self.keep_best and (self.best is None or mean < self.best["val_mae_mean_deg"]):
            self.best = {"iteration": int(iteration), "env_steps": int(env_steps), "val_mae_mean_deg": mean,
                         "val_mae_deg": {j: float(mae[j]) for j in self.joints}, "params": params}
        fields: dict[str, Any] = {f"val_mae_{j}_deg": float(mae[j]) for j in self.joints}
        fields.update(val_mae_mean_deg=mean, val_wall_s=time.perf_counter() - t0)
        return fields

    def line(self, row: dict[str, Any]) -> str:
        """A progress-log line of an evaluated row."""
        mae = "/".join(f"{row[f'val_mae_{j}_deg']:.2f}" for j in self.joints)
        best = ""
        if self.best is not None:
            best = f"; best {self.best['val_mae_mean_deg']:.2f} at env step {self.best['env_steps']:,d}"
        return (f"validation at env step {row['env_steps']:,d} ({len(self.validator)} episodes, "
                f"{row['val_wall_s']:.1f} s): MAE {'/'.join(self.joints)} {mae} deg, mean "
                f"{row['val_mae_mean_deg']:.2f}{best}")

    def checkpoint_args(self, name: str = "best") -> dict[str, Any]:
        """`ddpg.save` keyword arguments that keep the best params in the checkpoint, as extra `name`
        (a sweep's checkpoint holds one per member)."""
        if self.best is None:
            return {"extras": {}, "extra_meta": {}}
        meta = {k: v for k, v in self.best.items() if k != "params"}
        return {"extras": {name: self.best["params"]}, "extra_meta": {name: meta}}

    def restore(self, checkpoint_dir: Path, step: int, meta: dict[str, Any], template: Any,
                name: str = "best") -> None:
        """Take the best params saved as extra `name` with checkpoint `step` (template: one run's
        unreplicated params)."""
        from exojax.agents.ddpg.checkpoint import load_extra

        best = meta.get("extra", {}).get(name)
        if not self.keep_best or best is None:
            return
        self.best = {**best, "params": load_extra(checkpoint_dir, step, name, template)}

    def export_choice(self, params: Any, iteration: int, env_steps: int
                      ) -> tuple[Any, int, int, dict[str, Any] | None]:
        """(params, iteration, env_steps, selected) to export: the last ones, or the best with how they were chosen."""
        if not self.keep_best or self.best is None:
            return params, iteration, env_steps, None
        from exojax.pipeline.policy_io import selection

        b = self.best
        return b["params"], b["iteration"], b["env_steps"], selection(b)

    def summary(self) -> dict[str, Any] | None:
        """The run.json entry of the exported policy's choice (None when the last is exported)."""
        if not self.keep_best or self.best is None:
            return None
        return {"policy": "best", **{k: v for k, v in self.best.items() if k != "params"}}

    def draw(self, rows: Sequence[dict[str, Any]], path: Path) -> Path | None:
        """Write val_curve.png: validation MAE per joint against env steps and against training wall time."""
        from exojax.eval.figures import validation_curve

        chosen = self.best["env_steps"] if self.keep_best and self.best is not None else None
        return validation_curve(rows, self.joints, path, chosen_env_steps=chosen)


def val_rows(rows: Sequence[dict[str, Any]], joints: Sequence[str]) -> list[dict[str, Any]]:
    """The rows that hold an evaluation (finite val_mae_<joint>_deg for every joint)."""
    out = []
    for r in rows:
        try:
            vals = [float(r[f"val_mae_{j}_deg"]) for j in joints]
        except (KeyError, TypeError, ValueError):
            continue
        if all(math.isfinite(v) for v in vals):
            out.append(r)
    return out
