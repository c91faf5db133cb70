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
                               [--config FILE] [--drive impedance] [--set key=value ...]

writes `<controller>[_impedance]_grid.csv` (one row per grid point: gains, MAE per joint,
failures) and prints the chosen gains (copied into `exojax.eval.controllers` or
`exojax.sim.env_config` by hand, so a result in the repository never changes silently).
On the impedance drive the gains are the physics-rate driver's (`env.driver.kp / kd`, or
`ct_wn / ct_zeta` with its computed-torque feedback); they are model constants there (the
implicit damping lives in the actuator), so each grid point compiles its own env.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from exojax.gait import JOINTS

TUNE_SEED = 20240611
PD_KP_GRID = (1200.0, 2400.0, 4800.0, 9600.0, 19200.0)  # N m / rad
PD_KD_GRID = (5.0, 10.0, 20.0, 40.0)  # N m s / rad
CT_WN_GRID = (80.0, 110.0, 140.0, 170.0)  # rad/s
CT_ZETA_GRID = (0.35, 0.5, 0.7)  # damping ratio
DRIVER_KP_GRID = (5000.0, 10000.0, 20000.0, 40000.0, 80000.0)  # N m / rad, physics-rate driver
DRIVER_KD_GRID = (50.0, 100.0, 200.0, 400.0)  # N m s / rad
DRIVER_WN_GRID = (100.0, 200.0, 400.0)  # rad/s, physics-rate computed torque
DRIVER_ZETA_GRID = (0.7, 1.0)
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
        for j in JOINTS:
            row[f"mae_{j}_deg"] = float(res.metrics[f"mae_{j}_deg"][sl].mean())
        row["failures"] = int(res.metrics["failure"][sl].sum())
        row["episodes"] = n_ep
        rows.append(row)
    chosen = _choose(rows, ("kp", "kd") if controller == "pd" else ("wn", "zeta"))
    return rows, chosen


def _choose(rows: list[dict], gains: tuple[str, ...]) -> dict:
    """Per joint: the lowest gains among failure-free points within 1 % of the joint's best MAE."""
    ok = [r for r in rows if r["failures"] == 0] or rows
    chosen = {}
    for j in JOINTS:
        best = min(r[f"mae_{j}_deg"] for r in ok)
        near = [r for r in ok if r[f"mae_{j}_deg"] <= 1.01 * best]
        chosen[j] = min(near, key=lambda r: tuple(r[g] for g in gains))
    return chosen


def grid_search_driver(env_config, controller: str, *, seed: int = TUNE_SEED, scales=TUNE_SCALES,
                       repetitions: int = 1, grid: list[dict] | None = None,
                       batch_size: int = 180) -> tuple[list[dict], dict]:
    """The same search for the impedance drive's physics-rate feedback: one env per grid point."""
    import dataclasses

    from exojax.eval import controllers as C
    from exojax.eval.rollout import run_specs, specs_of
    from exojax.sim.env import ExoGaitEnv

    if controller == "pd":
        grid = grid or [{"kp": kp, "kd": kd} for kp, kd in itertools.product(DRIVER_KP_GRID, DRIVER_KD_GRID)]
        to_driver = lambda g: {"kp": (g["kp"],) * 3, "kd": (g["kd"],) * 3}  # noqa: E731
        gains = ("kp", "kd")
    elif controller == "computed-torque":
        grid = grid or [{"wn": wn, "zeta": z} for wn, z in itertools.product(DRIVER_WN_GRID, DRIVER_ZETA_GRID)]
        to_driver = lambda g: {"ct_wn": (g["wn"],) * 3, "ct_zeta": (g["zeta"],) * 3}  # noqa: E731
        gains = ("wn", "zeta")
    else:
        raise ValueError(f"controller {controller!r}: the search covers 'pd' and 'computed-torque'")
    base = C.env_config_for(controller, dataclasses.replace(env_config, drive="impedance"))
    rows = []
    for g in grid:
        cfg = dataclasses.replace(base, driver=dataclasses.replace(base.driver, **to_driver(g)))
        env = ExoGaitEnv(cfg)
        prot = tuning_specs(env, seed=seed, scales=scales, repetitions=repetitions)
        res = run_specs(env, C.make(controller, env), specs_of(prot), seed=seed, batch_size=batch_size)
        row = dict(g)
        for j in JOINTS:
            row[f"mae_{j}_deg"] = float(res.metrics[f"mae_{j}_deg"].mean())
        row["failures"] = int(res.metrics["failure"].sum())
        row["episodes"] = len(prot)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
        rows.append(row)
    return rows, _choose(rows, gains)


def main(argv: list[str] | None = None) -> int:
    """Run the search and write `<controller>_grid.csv` under --out."""
    from exojax.devices import configure_host_devices

    configure_host_devices()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", choices=("pd", "computed-torque"), default="pd")
    ap.add_argument("--out", type=Path, default=Path("docs/results/baselines"))
    ap.add_argument("--seed", type=int, default=TUNE_SEED)
    ap.add_argument("--config", type=Path, default=None, help="experiment TOML whose [env] to tune on "
                    "(default: the built-in EnvConfig)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key (env.model.physics_dt=0.001); repeatable")
    ap.add_argument("--drive", choices=("torque", "impedance"), default="torque",
                    help="impedance: search the physics-rate driver's gains")
    args = ap.parse_args(argv)

    from exojax.eval.tables import write_csv
    from exojax.config import apply_overrides
    from exojax.experiment import CONFIG_VERSION, experiment_from_dict, load_experiment
    from exojax.sim.env import ExoGaitEnv

    if args.config is not None:
        env_config = load_experiment(args.config, args.overrides).env
    else:
        env_config = experiment_from_dict(apply_overrides({"config_version": CONFIG_VERSION}, args.overrides),
                                          source="--set").env
    if args.drive == "impedance":
        rows, chosen = grid_search_driver(env_config, args.controller, seed=args.seed)
    else:
        rows, chosen = grid_search(ExoGaitEnv(env_config), args.controller, seed=args.seed)
    suffix = "_impedance" if args.drive == "impedance" else ""
    path = args.out / f"{args.controller.replace('-', '_')}{suffix}_grid.csv"
    write_csv(path, rows)
    print(f"wrote {path}")
    for j, r in chosen.items():
        gains = {k: v for k, v in r.items() if not k.startswith("mae") and k not in ("failures", "episodes")}
        print(f"{j}: {gains}  mae {r[f'mae_{j}_deg']:.3f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
