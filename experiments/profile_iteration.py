"""Where one training iteration's time goes, and how many cores it keeps busy.

Times compiled chunks of the training program on an experiment's env and agent, each part
apart, at 1 and at 2 XLA host devices (one child process per device count: the count is fixed
when jax starts):

- `env`: the batched env step alone (`num_envs` envs, random actions, auto-reset), scanned;
- `collect`: one iteration with no gradient update (the warm-up branch): actor forward,
  exploration noise, env step, replay insert, normaliser update;
- `train`: the full iteration (collect + `updates_per_iteration` updates, each with its
  own batch sample);
- `sweep3`: the full iteration of a 3-member sweep (members vmapped in one program).

Per row: compile seconds, milliseconds per iteration, env steps/s, updates/s and the CPU
share (process user + system CPU time over wall time; 200 % = both cores busy) over the timed
calls. Run it on an otherwise idle machine:

    python experiments/profile_iteration.py --config docs/results/driver/ddpg_expo08/sweep.toml \
        --out docs/results/learner/profile_iteration.csv
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ITERATIONS = 50  # iterations per compiled chunk
REPEATS = 3  # timed calls per part, after the compiling call
PARTS = ("env", "collect", "train", "sweep3")


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _time(fn, state) -> tuple[float, float, float, object]:
    """(compile + first call s, wall s per later call, CPU share over the later calls, state)."""
    import jax

    t0 = time.perf_counter()
    state, m = fn(state)
    jax.block_until_ready((state, m))
    first = time.perf_counter() - t0
    state, m = fn(state)  # a second untimed call: a state that came out of a call may retrace once
    jax.block_until_ready((state, m))
    w0, c0 = time.perf_counter(), _cpu_s()
    for _ in range(REPEATS):
        state, m = fn(state)
        jax.block_until_ready((state, m))
    wall = time.perf_counter() - w0
    return first, wall / REPEATS, (_cpu_s() - c0) / wall, state


def child(config_path: str, devices: int) -> list[dict]:
    """Measure every part in this process (jax started with `devices` host devices)."""
    from exojax.devices import configure_host_devices

    configure_host_devices(devices)
    import jax

    from exojax.agents import ddpg
    from exojax.agents.ddpg.state import env_sizes, prepare_env, strong
    from exojax.experiment import load_experiment, make_env
    from exojax.parallel import ENVS, make_mesh, per_block, spec, spmd

    cfg = load_experiment(config_path)
    env = prepare_env(make_env(cfg.env))
    agent = cfg.agent.replace(warmup_steps=0)
    n = agent.num_envs
    rows = []

    def row(part: str, first: float, per_call: float, cpu: float, updates_per_it: int, members: int = 1) -> None:
        it_s = per_call / ITERATIONS
        rows.append({"devices": devices, "part": part, "members": members, "compile_s": round(first - per_call, 2),
                     "ms_per_iteration": round(1e3 * it_s, 3), "env_steps_per_s": round(members * n / it_s, 1),
                     "updates_per_s": round(members * updates_per_it / it_s, 1), "cpu_percent": round(100 * cpu, 1)})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)

    # env alone: the same sharding as training (envs split over the devices), random actions
    per_dev = n // devices
    _, action_size = env_sizes(env)

    def env_chunk(carry):
        def body(c, _):
            s, k = c
            k, ka = jax.random.split(k)
            a = jax.random.uniform(ka, (per_dev, action_size), minval=-1.0, maxval=1.0)
            return (strong(jax.vmap(env.step)(s, a)), k), s.reward.sum()
        carry, r = jax.lax.scan(body, carry, None, length=ITERATIONS)
        return carry, r.sum()

    keys = jax.random.split(jax.random.key(0), n).reshape(devices, per_dev)
    mesh = make_mesh(devices, 1, jax.devices()[:devices])
    reset = spmd(per_block(lambda k: strong(jax.vmap(env.reset)(k))), mesh, spec(ENVS), spec(ENVS))
    env_state = reset(keys)  # strong types: no retrace
    carry = (env_state, jax.random.split(jax.random.key(1), devices))
    first, per_call, cpu, _ = _time(spmd(per_block(env_chunk), mesh, spec(ENVS), spec(ENVS)), carry)
    row("env", first, per_call, cpu, 0)

    for part, a_cfg in (("collect", agent.replace(warmup_steps=2**30)), ("train", agent)):
        chunk = ddpg.make_train_chunk(env, a_cfg, ITERATIONS)
        state = ddpg.init(env, a_cfg, 0)
        first, per_call, cpu, _ = _time(chunk, state)
        row(part, first, per_call, cpu, 0 if part == "collect" else a_cfg.updates_per_iteration)
        del chunk, state

    seeds = [0, 1, 2]
    chunk = ddpg.make_sweep_chunk(env, agent, ITERATIONS, members=len(seeds))
    state = ddpg.init_sweep(env, agent, seeds)
    first, per_call, cpu, _ = _time(chunk, state)
    row("sweep3", first, per_call, cpu, agent.updates_per_iteration, members=len(seeds))
    return rows


def main() -> None:
    """Run one child per device count and write the CSV."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="experiment TOML (its env and agent)")
    p.add_argument("--out", type=Path, help="CSV to write (refuses to overwrite)")
    p.add_argument("--devices", type=int, nargs="+", default=[1, 2])
    p.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.config, args.child)))
        return
    if args.out is None:
        raise SystemExit("--out is required")
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; choose another --out (results are never overwritten)")
    rows = []
    for d in args.devices:
        env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
        out = subprocess.run([sys.executable, __file__, "--config", args.config, "--child", str(d)], env=env,
                             check=True, stdout=subprocess.PIPE, text=True).stdout
        rows.extend(json.loads(out.strip().splitlines()[-1]))
    from exojax import tabular

    args.out.parent.mkdir(parents=True, exist_ok=True)
    tabular.write_csv(args.out, rows, list(rows[0]))


if __name__ == "__main__":
    main()
