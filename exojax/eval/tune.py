"""Gain search for the PD and computed-torque baselines, on the TRAINING patterns only.

Episodes: every pattern of the desired (training) set x `scales` x `repetitions`, with
baseline users drawn from the tuning seed (TUNE_SEED, not any evaluation seed) through the
same generator as the protocol (`build_protocol` with stage 0). Every grid point uses the
same gains on all three joints and runs in one compiled program (the gains are per-episode
inputs). Each joint then takes, among points with no failed episode whose mean MAE on that
joint is within 1 % of the joint's best (differences below the noise of 45 episodes), the
one with the lowest gains (kp, then kd; wn, then zeta): of two equally accurate settings the
softer one chatters less. Joints interact through the body, so the chosen
combination is a coordinate-wise pick from a uniform-gain grid, validated by evaluating
it (`evaluate --controller pd` on the protocol), not a joint optimum.

    python -m exojax.eval.tune [--out docs/results/baselines] [--controller pd|computed-torque]

writes `<controller>_grid.csv` (one row per grid point: gains, MAE per joint, failures) and
prints the chosen gains (copied into `exojax.eval.controllers` by hand, so a result in the
repository never changes silently).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

TUNE_SEED = 20240611
PD_KP_GRID = (1200.0, 2400.0, 4800.0, 9600.0, 19200.0)  # N m / rad
PD_KD_GRID = (5.0, 10.0, 20.0, 40.0)  # N m s / rad
CT_WN_GRID = (80.0, 110.0, 140.0, 170.0)  # rad/s
CT_ZETA_GRID = (0.35, 0.5, 0.7)  # damping ratio
CT_LOOKAHEAD = 0.5  # control steps: half the zero-order hold (a native pre-check had 0.5 >= 0 and 1)
TUNE_SCALES = (0.5, 0.85, 1.2)


def tuning_specs(env, *, seed: int = TUNE_SEED, scales=TUNE_SCALES, repetitions: int = 1):
    """The training-set episodes of the search (a stage-0 protocol over env.desired_set)."""
    from exojax.eval.protocol import build_protocol

    u = env.config.user
    return build_protocol(0, env.desired_set, env.baseline_set, seed=seed, kp_range=u.kp_range,
                          kd_range=u.kd_range, torque_limit_range=u.torque_limit_range,
                          scales=tuple(scales), repetitions=repetitions)


def grid_search(env, controller: str, *, seed: int = TUNE_SEED, scales=TUNE_SCALES, repetitions: int = 1,
                grid: list[dict] | None = None, batch_size: int = 180) -> tuple[list[dict], dict]:
    """Run every grid point on the training episodes; returns (rows, chosen per-joint values)."""
    from exojax.eval import controllers as C
    from exojax.eval.rollout import run_specs, specs_of

    prot = tuning_specs(env, seed=seed, scales=scales, repetitions=repetitions)
    n_ep = len(prot)
    if controller == "pd":
        grid = grid or [{"kp": kp, "kd": kd} for kp, kd in itertools.product(PD_KP_GRID, PD_KD_GRID)]
        ctrl = C.pd(env)
        per_point = [{"kp": np.full(3, g["kp"], np.float32), "kd": np.full(3, g["kd"], np.float32)} for g in grid]
    elif controller == "computed-torque":
        grid = grid or [{"wn": wn, "zeta": z, "lookahead": CT_LOOKAHEAD}
                        for wn, z in itertools.product(CT_WN_GRID, CT_ZETA_GRID)]
        ctrl = C.computed_torque(env)
        per_point = [{"kp": np.full(3, g["wn"] ** 2, np.float32),
                      "kd": np.full(3, 2.0 * g["zeta"] * g["wn"], np.float32),
                      "lookahead": np.float32(g["lookahead"])} for g in grid]
    else:
        raise ValueError(f"controller {controller!r}: the search covers 'pd' and 'computed-torque'")
    # One program: episode e of grid point g is row g * n_ep + e; every grid point sees the
    # same episodes from the same reset states (common random numbers).
    params = {k: np.stack([p[k] for p in per_point for _ in range(n_ep)]) for k in per_point[0]}
    base = specs_of(prot)
    import jax

    specs = jax.tree_util.tree_map(lambda x: np.tile(np.asarray(x), len(grid)), base)
    res = run_specs(env, ctrl, specs, seed=seed, params_per_episode=True,
                    batch_size=batch_size, params=params, key_index=np.tile(np.arange(n_ep), len(grid)))
    rows = []
    for g_i, g in enumerate(grid):
        sl = slice(g_i * n_ep, (g_i + 1) * n_ep)
        row = dict(g)
        for j in ("hip", "knee", "ankle"):
            row[f"mae_{j}_deg"] = float(res.metrics[f"mae_{j}_deg"][sl].mean())
        row["failures"] = int(res.metrics["failure"][sl].sum())
        row["episodes"] = n_ep
        rows.append(row)
    ok = [r for r in rows if r["failures"] == 0] or rows
    gains = ("kp", "kd") if controller == "pd" else ("wn", "zeta")
    chosen = {}
    for j in ("hip", "knee", "ankle"):
        best = min(r[f"mae_{j}_deg"] for r in ok)
        near = [r for r in ok if r[f"mae_{j}_deg"] <= 1.01 * best]
        chosen[j] = min(near, key=lambda r: tuple(r[g] for g in gains))
    return rows, chosen


def main(argv: list[str] | None = None) -> int:
    """Run the search and write `<controller>_grid.csv` under --out."""
    from exojax.devices import configure_host_devices

    configure_host_devices()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", choices=("pd", "computed-torque"), default="pd")
    ap.add_argument("--out", type=Path, default=Path("docs/results/baselines"))
    ap.add_argument("--seed", type=int, default=TUNE_SEED)
    args = ap.parse_args(argv)

    from exojax.eval.tables import write_csv
    from exojax.sim.env import ExoGaitEnv
    from exojax.sim.env_config import EnvConfig

    env = ExoGaitEnv(EnvConfig())
    rows, chosen = grid_search(env, args.controller, seed=args.seed)
    path = args.out / f"{args.controller.replace('-', '_')}_grid.csv"
    write_csv(path, rows)
    print(f"wrote {path}")
    for j, r in chosen.items():
        gains = {k: v for k, v in r.items() if not k.startswith("mae") and k not in ("failures", "episodes")}
        print(f"{j}: {gains}  mae {r[f'mae_{j}_deg']:.3f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
