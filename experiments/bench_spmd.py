"""The training chunk as one SPMD program (jit of shard_map, what `ddpg.make_train_chunk` builds) against the
same chunk body under `jax.pmap`, side by side in one process on the host devices.

Both run the default experiment's chunk (64 envs, 8 updates per iteration) from copies of one
train state, in turns (pmap, SPMD, pmap, SPMD, ...), after one warm-up call each; the figure
is the best of the timed calls. Writes docs/results/processes/spmd_vs_pmap.csv.

    python experiments/bench_spmd.py [ITERATIONS] [REPEATS]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from exojax.devices import configure_host_devices

configure_host_devices(2)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from exojax.agents import ddpg  # noqa: E402
from exojax.agents.ddpg.state import AXIS, make_layout, prepare_env  # noqa: E402
from exojax.agents.ddpg.train import chunk_body  # noqa: E402
from exojax.experiment import load_experiment, make_env  # noqa: E402
from exojax.tabular import write_csv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "results" / "processes" / "spmd_vs_pmap.csv"


def main(iterations: int = 50, repeats: int = 4) -> None:
    """Time both programs in turns; write and print one row per program."""
    cfg = load_experiment(REPO / "experiments" / "torque.toml")
    agent = cfg.agent.replace(warmup_steps=0)  # updates from the first iteration: the full iteration's cost
    env = prepare_env(make_env(cfg.env))
    lay = make_layout(agent)
    programs = {
        "pmap": jax.pmap(chunk_body(env, agent, lay, iterations), axis_name=AXIS, donate_argnums=0),
        "spmd": ddpg.make_train_chunk(env, agent, iterations),
    }
    # pmap takes the state as host arrays (it shards them itself), the SPMD program as `ddpg.init` gives it
    states = {"pmap": jax.tree.map(np.asarray, jax.device_get(ddpg.init(env, agent, 0))),
              "spmd": ddpg.init(env, agent, 0)}
    best = {name: float("inf") for name in programs}
    compile_s = {}
    for r in range(repeats + 1):
        for name, fn in programs.items():
            t0 = time.perf_counter()
            states[name], metrics = fn(states[name])
            jax.block_until_ready(metrics)
            dt = time.perf_counter() - t0
            if r == 0:
                compile_s[name] = dt
            else:
                best[name] = min(best[name], dt)
    same = all((a == b).all() for a, b in zip(jax.tree.leaves(ddpg.unreplicate(states["pmap"].params)),
                                              jax.tree.leaves(ddpg.unreplicate(states["spmd"].params))))
    rows = [{"program": name, "devices": jax.device_count(), "iterations": iterations,
             "env_steps_per_s": round(iterations * agent.num_envs / best[name], 1),
             "updates_per_s": round(iterations * agent.updates_per_iteration / best[name], 1),
             "first_call_s": round(compile_s[name], 1),
             "ratio_to_pmap": round(best["pmap"] / best[name], 3), "same_params": same} for name in programs]
    for row in rows:
        print(row, flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_csv(OUT, rows, list(rows[0]))


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
