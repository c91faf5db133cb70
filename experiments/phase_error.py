"""Where in the gait cycle the driver's error lies: tracking error and motor saturation per phase.

Runs controllers on the physics-rate driver (the `docs/results/driver/` setting: impedance
drive, 1 ms physics steps) over the Stage 1 protocol with `--repetitions` repetitions (eval
seed 0), and bins every control step of every episode by its phase in the cycle (heel strike
= 0 %, 10 bins). Per bin and joint: the mean absolute error (deg) and the share of steps with the
exo motor at its torque limit. The controllers are `pd` (zero action) and each exported policy
given with `--policy NAME=FOLDER` (its env settings must match the experiment's).

    python experiments/phase_error.py --config docs/results/driver/ddpg/members/0/config.toml \
        --policy ddpg=docs/results/driver/ddpg/members/0/policy --out docs/results/driver/phase_error.csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from physics_dt import stage1_protocol  # experiments/ is on sys.path when run as a script

from exojax.devices import configure_host_devices

BINS = 10
AT_LIMIT = 0.999  # |torque| >= this x the limit counts as saturated


def phase_table(name: str, angle: np.ndarray, goal: np.ndarray, torque: np.ndarray, length: np.ndarray,
                limit: float, joints: tuple[str, ...]) -> list[dict]:
    """Rows (controller, phase bin) of MAE deg and at-limit share per joint, from one rollout's traces."""
    e, t1, j = angle.shape
    steps = np.arange(1, t1)  # step k's error is measured after the k-th control step
    phase = steps[None, :] / length[:, None]  # (E, T)
    live = steps[None, :] <= length[:, None]
    err = np.abs(angle[:, 1:] - goal[:, 1:])  # (E, T, J)
    sat = np.abs(torque) >= AT_LIMIT * limit
    rows = []
    for b in range(BINS):
        m = live & (phase > b / BINS) & (phase <= (b + 1) / BINS)
        row = {"controller": name, "phase_from_pct": 100 * b // BINS, "phase_to_pct": 100 * (b + 1) // BINS,
               "steps": int(m.sum())}
        for k, jn in enumerate(joints[:3]):
            row[f"mae_{jn}_deg"] = float(err[..., k][m].mean())
        for k, jn in enumerate(joints[:3]):
            row[f"at_limit_{jn}_pct"] = float(100 * sat[..., k][m].mean())
        rows.append(row)
    return rows


def main() -> None:
    """Evaluate `pd` and each policy, write one CSV row per controller and phase bin."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, required=True, help="experiment TOML (its env)")
    p.add_argument("--policy", action="append", default=[], metavar="NAME=FOLDER")
    p.add_argument("--repetitions", type=int, default=2)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    if a.out.exists():
        raise SystemExit(f"{a.out} exists; choose another --out (results are never overwritten)")
    configure_host_devices()

    from exojax import gait
    from exojax.eval import controllers as C
    from exojax.eval.rollout import run_protocol
    from exojax.eval.tables import write_csv
    from exojax.experiment import load_experiment
    from exojax.sim.env import ExoGaitEnv

    base = load_experiment(a.config, ["env.drive=impedance", "env.model.physics_dt=0.001"]).env
    pats, baseline, prot = stage1_protocol(base, a.repetitions)
    runs = [("pd", None)] + [tuple(s.split("=", 1)) for s in a.policy]
    rows = []
    for name, folder in runs:
        env_cfg = C.env_config_for("pd" if folder is None else "policy", base)
        env = ExoGaitEnv(env_cfg, desired=pats, baseline=baseline)
        ctrl = C.make("pd", env) if folder is None else C.policy(env, folder)
        res = run_protocol(env, prot, ctrl, seed=0)
        length = res.metrics["length"].astype(int)
        got = phase_table(name, res.angle_deg, res.goal_deg, res.exo_torque, length, env_cfg.torque_limit,
                          res.joint_names)
        overall = {j: float(res.metrics[f"mae_{j}_deg"].mean()) for j in gait.JOINTS}
        print(f"{name}: {len(prot)} episodes, MAE {overall}", flush=True)
        rows.extend(got)
    write_csv(a.out, rows)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
