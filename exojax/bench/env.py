"""Env benchmark: control steps/s of the full exo gait env next to the bare physics rate.

The env step = `n_substeps` physics steps plus everything around them: pattern lookups,
the user's PD law per substep, observation, reward, metrics and auto-reset (a fresh
`reset` computed for every env every step, kept where an episode ended). The bare rate is
the physics benchmark's MJX steps/s divided by `n_substeps` (the same physics per control
step, nothing else), so `env / bare` is the env's own overhead. Both split the batch over
the host devices (one SPMD program); each measurement runs in its own subprocess under a timeout.

Run: `exojax bench env [--quick]` or `python -m exojax.bench.env`.
"""

from __future__ import annotations

import sys
import time

from exojax.bench.physics import _fmt, _mjx_subprocess, run_measurement, section_main

BATCHES = (1, 16, 64, 256, 1024)
QUICK_BATCHES = (1, 64, 256)


# (drive, physics_dt s, user update_dt s): the drive rows, at one batch size.
DRIVES = (("torque", 0.005, 0.005), ("impedance", 0.005, 0.005), ("impedance", 0.002, 0.01),
          ("impedance", 0.001, 0.005))
DRIVE_BATCH = 64


def measure_env(batch: int, nsteps: int, repeats: int = 2, drive: str = "torque", physics_dt: float = 0.005,
                update_dt: float = 0.005) -> dict:
    """Env control steps/s (random actions, auto-reset on) for `batch` envs, compile apart."""
    import jax
    import numpy as np

    from exojax.sim.env import ExoGaitEnv
    from exojax.sim.env_config import EnvConfig, UserConfig
    from exojax.sim.model import ModelConfig
    from exojax.agents.wrappers import AutoResetWrapper
    from exojax.parallel import ENVS, make_mesh, per_block, spec, spmd

    cfg = EnvConfig(drive=drive, model=ModelConfig(physics_dt=physics_dt), user=UserConfig(update_dt=update_dt))
    env = AutoResetWrapper(ExoGaitEnv(cfg))
    devices = jax.local_devices()
    ndev = len(devices) if batch % len(devices) == 0 and batch >= len(devices) else 1
    per = batch // ndev
    keys = jax.random.split(jax.random.PRNGKey(0), batch).reshape(ndev, per, -1)

    def rollout(state, key):
        def body(carry, _):
            s, k = carry
            k, ka = jax.random.split(k)
            a = jax.random.uniform(ka, (per, env.action_size), minval=-1.0, maxval=1.0)
            return (jax.vmap(env.step)(s, a), k), None
        return jax.lax.scan(body, (state, key), None, length=nsteps)[0]

    mesh = make_mesh(ndev, 1, devices[:ndev])
    reset = spmd(per_block(jax.vmap(env.reset)), mesh, in_specs=spec(ENVS), out_specs=spec(ENVS))
    fn = spmd(per_block(rollout), mesh, in_specs=(spec(ENVS), spec(ENVS)), out_specs=spec(ENVS))
    state = reset(keys)
    key = jax.random.split(jax.random.PRNGKey(1), ndev)
    t0 = time.perf_counter()
    state, key = fn(state, key)
    jax.block_until_ready(state.obs)
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, key = fn(state, key)
        jax.block_until_ready(state.obs)
        best = min(best, time.perf_counter() - t0)
    return {
        "batch": batch,
        "devices": ndev,
        "steps_per_s": batch * nsteps / best,
        "compile_s": max(first - best, 0.0),
        "finite": bool(np.isfinite(np.asarray(state.obs)).all()),
        "n_substeps": env.unwrapped.n_substeps,
        "error": "",
    }


def _env_subprocess(batch: int, nsteps: int, timeout: float, **options) -> dict:
    code = (
        "from exojax.bench.env import measure_env\n"
        "a = json.loads(sys.argv[1])\n"
        "print('RESULT', json.dumps(measure_env(**a)))\n"
    )
    result, error = run_measurement(code, {"batch": batch, "nsteps": nsteps, **options}, timeout)
    if result is not None:
        return result
    return {"batch": batch, "devices": 0, "steps_per_s": float("nan"), "compile_s": float("nan"),
            "finite": False, "n_substeps": 0, "error": error}


def run(quick: bool = False, timeout: float = 240.0, log=print) -> str:
    """Measure and return the Markdown report (also logged row by row)."""
    nsteps = 25 if quick else 100
    lines = [
        "## Env: full exo gait env vs bare physics (control steps/s)",
        "",
        f"{nsteps} control steps per call, random actions in [-1, 1], auto-reset on; bare = MJX "
        "physics steps/s / n_substeps on the same model. Batch split over the host devices (one SPMD program).",
        "",
        "| batch | env steps/s | env compile s | bare physics control-steps/s | env / bare | devices |",
        "|---|---|---|---|---|---|",
    ]
    log("\n".join(lines))
    for batch in QUICK_BATCHES if quick else BATCHES:
        e = _env_subprocess(batch, nsteps, timeout)
        sub = e["n_substeps"] or 2
        p = _mjx_subprocess({}, batch, nsteps * sub, timeout)
        bare = p.steps_per_s / sub
        note = f" ({e['error']})" if e["error"] else ("" if e["finite"] else " (non-finite!)")
        row = (f"| {batch} | {_fmt(e['steps_per_s'])}{note} | {e['compile_s']:.1f} | {_fmt(bare)} | "
               f"{e['steps_per_s'] / bare:.2f} | {e['devices']} |")
        lines.append(row)
        log(row)
    head = [
        "",
        f"### Drives and physics steps (batch {DRIVE_BATCH})",
        "",
        "torque = the action held for the control step; impedance = the driver's PD law every physics "
        "step (implicit damping). The user's torque is recomputed every update_dt.",
        "",
        "| drive | physics_dt ms | user update_dt ms | substeps | env steps/s | env compile s |",
        "|---|---|---|---|---|---|",
    ]
    lines += head
    log("\n".join(head))
    for drive, dt, upd in DRIVES:
        e = _env_subprocess(DRIVE_BATCH, nsteps, timeout, drive=drive, physics_dt=dt, update_dt=upd)
        note = f" ({e['error']})" if e["error"] else ("" if e["finite"] else " (non-finite!)")
        row = (f"| {drive} | {dt * 1e3:g} | {upd * 1e3:g} | {e['n_substeps']} | {_fmt(e['steps_per_s'])}{note} | "
               f"{e['compile_s']:.1f} |")
        lines.append(row)
        log(row)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """`python -m exojax.bench.env [--quick]`."""
    return section_main(run, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
