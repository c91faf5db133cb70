"""What the PD driver's error is made of: Stage 1 and 2 MAE of `pd` on the driver per exo torque limit.

A diagnostic, not a device: the H2's motors give 220 N m. Raising the limit (the env's and the
model's) shows how much of the error the motor's saturation causes; `at_limit_pct` is the share of
control steps at which the exo joint's torque sits at its limit. Stage 1 and Stage 2 protocols
with `--repetitions` repetitions (default 2: 80 and 224 episodes), eval seed 0, the driver's
default gains, 1 ms physics steps (the `docs/results/driver/` setting).

    python experiments/torque_limit.py [--out docs/results/driver/torque_limit.csv]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from physics_dt import diagnostic_args  # experiments/ is on sys.path when run as a script

from exojax.devices import configure_host_devices

LIMITS = (220.0, 300.0, 400.0, 600.0, 1000.0)  # N m
STAGES = (1, 2)


def main() -> None:
    """Evaluate `pd` at every limit and write one CSV row per limit and stage."""
    a = diagnostic_args(__doc__, "docs/results/driver/torque_limit.csv", 2)
    configure_host_devices()

    from exojax import gait, tabular
    from exojax.eval.protocol import stage_prefix
    from exojax.eval.run import evaluate
    from exojax.eval.tables import write_csv
    from exojax.experiment import load_experiment

    rows = []
    for limit in LIMITS:
        cfg = load_experiment(a.config, ["env.drive=impedance", "env.model.physics_dt=0.001",
                                         f"env.torque_limit={limit}", f"env.model.exo_torque_limit={limit}"])
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            evaluate(cfg.env, Path(tmp) / "pd", stages=STAGES, controller="pd", seed=0, scales=cfg.eval.scales,
                     repetitions=a.repetitions, unseen_set=cfg.eval.unseen_set)
            wall = time.perf_counter() - t0
            for stage in STAGES:
                prefix = stage_prefix(stage)
                by_joint = {t: {r["joint"]: r for r in tabular.read_csv(Path(tmp) / "pd" / f"{prefix}_{t}.csv")}
                            for t in ("overall", "safety")}
                row = {"torque_limit_nm": limit, "stage": stage,
                       "episodes": int(by_joint["overall"]["hip"]["episodes"])}
                for j in gait.JOINTS:
                    row[f"mae_{j}_deg"] = float(by_joint["overall"][j]["mae_deg_mean"])
                for j in gait.JOINTS:
                    row[f"at_limit_{j}_pct"] = float(by_joint["safety"][j]["at_torque_limit_pct_mean"])
                row["wall_s_incl_compile"] = wall
                print(row, flush=True)
                rows.append(row)
    write_csv(a.out, rows)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
