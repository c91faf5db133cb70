"""The user and the driver at each physics step: Stage 1 MAE of `zero` and `pd` per physics_dt.

The user's torque is recomputed every `env.user.update_dt` and held, so the user alone (`zero`)
should track the same at every physics_dt; the driver's PD gains (tuned at 1 ms) show what a
coarser physics step costs. Stage 1 protocol with 1 repetition (40 episodes), eval seed 0; the driver's gains are
the defaults (tuned at 1 ms), so a failure at 5 ms says those gains need the finer step.

    python experiments/physics_dt.py [--out docs/results/driver/physics_dt.csv]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from exojax.devices import configure_host_devices

# (physics_dt s, user update_dt s): 2 ms needs a user update that is a multiple of it.
SETTINGS = ((0.005, 0.005), (0.001, 0.005), (0.005, 0.01), (0.002, 0.01), (0.001, 0.01))
CONTROLLERS = ("zero", "pd")


def diagnostic_args(doc: str, out: str, repetitions: int) -> argparse.Namespace:
    """--config (default experiments/torque.toml), --out CSV and --repetitions of a driver diagnostic script."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--config", type=Path, default=Path(__file__).parent / "torque.toml")
    p.add_argument("--out", type=Path, default=Path(out))
    p.add_argument("--repetitions", type=int, default=repetitions)
    return p.parse_args()


def stage1_protocol(env_cfg, repetitions: int) -> tuple:
    """(Stage 1 patterns, baseline set, protocol) of a driver diagnostic: eval seed 0, the paper's scales,
    the users drawn from `env_cfg.user`'s ranges."""
    from exojax import gait
    from exojax.eval.protocol import SCALES, build_protocol, stage_patterns

    pats = stage_patterns(1, gait.load_set(env_cfg.desired_set))
    baseline = gait.load_set(env_cfg.baseline_set)
    u = env_cfg.user
    prot = build_protocol(1, pats, baseline, seed=0, kp_range=u.kp_range, kd_range=u.kd_range,
                          torque_limit_range=u.torque_limit_range, scales=SCALES, repetitions=repetitions)
    return pats, baseline, prot


def main() -> None:
    """Evaluate every setting x controller and write one CSV row each."""
    a = diagnostic_args(__doc__, "docs/results/driver/physics_dt.csv", 1)
    configure_host_devices()

    from exojax import gait
    from exojax.eval import controllers as C
    from exojax.eval.rollout import run_protocol
    from exojax.eval.tables import write_csv
    from exojax.experiment import load_experiment
    from exojax.sim.env import ExoGaitEnv

    base = load_experiment(a.config, ["env.drive=impedance"]).env
    pats, baseline, prot = stage1_protocol(base, a.repetitions)
    rows = []
    for dt, upd in SETTINGS:
        cfg = dataclasses.replace(base, model=dataclasses.replace(base.model, physics_dt=dt),
                                  user=dataclasses.replace(base.user, update_dt=upd))
        for name in CONTROLLERS:
            env_cfg = C.env_config_for(name, cfg)
            env = ExoGaitEnv(env_cfg, desired=pats, baseline=baseline)
            t0 = time.perf_counter()
            res = run_protocol(env, prot, C.make(name, env), seed=0)
            row = {"controller": name, "drive": env_cfg.drive,
                   "physics_dt_ms": dt * 1e3, "user_update_dt_ms": upd * 1e3}
            for j in gait.JOINTS:
                row[f"mae_{j}_deg"] = float(res.metrics[f"mae_{j}_deg"].mean())
            row["failures"] = int(res.metrics["failure"].sum())
            row["episodes"] = len(prot)
            row["wall_s_incl_compile"] = time.perf_counter() - t0
            print(row, flush=True)
            rows.append(row)
    write_csv(a.out, rows)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
