"""`exojax sweep --ensemble`: the members combined into DIR/ensemble (`exojax ensemble`), evaluated, summarised."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence


def ensemble_rows(out: Path, dirs: list[Path], stages: tuple[int | str, ...], evaluate_run: Any, names: Sequence[str],
                  log: Any) -> list[dict[str, Any]]:
    """Combine the members into out/ensemble, evaluate it; its summary rows (source ensemble_stage<s>)."""
    from exojax.eval.protocol import stage_prefix
    from exojax.pipeline import ensemble as ensemble_lib
    from exojax.pipeline.runs import eval_overall

    folder = out / "ensemble"
    ensemble_lib.write_safely(dirs, folder)
    log(f"ensemble of {len(dirs)} members: {folder / 'policy'}")
    if evaluate_run is None:
        return []
    res = evaluate_run(folder, stages=stages, controller="policy", engine="mjx")
    rows = []
    for s in stages:
        ov = eval_overall(res, folder, s)
        for j, v in ov.items():
            rows.append({**{k: "all" for k in names}, "source": f"ensemble_{stage_prefix(s)}", "joint": j,
                         "seeds": len(dirs),
                         "mae_deg_mean": v, "mae_deg_sd": math.nan})
        log(f"evaluated the ensemble, stage {s}: " + ", ".join(f"{j} {v:.2f}" for j, v in ov.items()))
    return rows
