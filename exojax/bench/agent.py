"""Benchmark of the DDPG learner: updates/s and env steps/s after compile, plus compile time.

Grid: actor/critic widths (3 hidden layers) x batch size x UTD (1 env / 16 envs / 128 envs,
one gradient update per iteration = UTD 1, 1/16, 1/128) on two tasks:
`pendulum` (gym Pendulum-v1 dynamics written in pure JAX with the brax interface, below) and
`mjx_pendulum` (brax's inverted_pendulum on the MJX backend). Prints a Markdown table.
Reference (measurements.md, one core, 256x256, batch 256, Pendulum): rejax TD3 235 env
steps/s at UTD 1 and 3,045 at 16 envs UTD 1/16; sbx DDPG 160 / 2,282; SB3 DDPG 103 / 1,430.
`--reference-python PY` runs rejax's TD3 (installed in the environment of PY, e.g. a second
venv: rejax is no exojax dependency) at the same settings in the same run, each rejax row
right after the matching exojax rows, and ends with the ratios.

    python -m exojax.bench.agent [--tasks pendulum mjx_pendulum] [--widths 64 256]
        [--batches 32 256] [--envs 1 16 128] [--devices 1] [--iterations 200]
        [--algos ddpg td3] [--layers 2] [--reference-python /path/to/rejax-venv/bin/python]
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from exojax.config import ConfigError

HELP = "benchmark the DDPG learner (updates/s, env steps/s, compile time)"


def make_pendulum_env() -> Any:
    """Gym Pendulum-v1 (swing-up, torque <= 2, 200-step time limit) as a brax Env in pure JAX."""
    import jax
    import jax.numpy as jnp
    from brax.envs.base import Env, State

    class Pendulum(Env):
        max_speed, max_torque, dt, g, m, length, horizon = 8.0, 2.0, 0.05, 10.0, 1.0, 1.0, 200

        def _obs(self, th: jax.Array, thdot: jax.Array) -> jax.Array:
            return jnp.stack([jnp.cos(th), jnp.sin(th), thdot])

        def reset(self, rng: jax.Array) -> State:
            k1, k2, k3 = jax.random.split(rng, 3)
            th = jax.random.uniform(k1, (), minval=-jnp.pi, maxval=jnp.pi)
            thdot = jax.random.uniform(k2, (), minval=-1.0, maxval=1.0)
            z = jnp.zeros(())
            info = {"rng": k3, "steps": z, "truncation": z, "th": th, "thdot": thdot}
            return State(None, self._obs(th, thdot), z, z, {"cost": z}, info)

        def step(self, state: State, action: jax.Array) -> State:
            th, thdot = state.info["th"], state.info["thdot"]
            u = jnp.clip(action[0], -1.0, 1.0) * self.max_torque
            ang = (th + jnp.pi) % (2 * jnp.pi) - jnp.pi
            cost = ang ** 2 + 0.1 * thdot ** 2 + 0.001 * u ** 2
            thdot = jnp.clip(thdot + (3 * self.g / (2 * self.length) * jnp.sin(th)
                                      + 3.0 / (self.m * self.length ** 2) * u) * self.dt,
                             -self.max_speed, self.max_speed)
            th = th + thdot * self.dt
            steps = state.info["steps"] + 1
            trunc = jnp.where(steps >= self.horizon, 1.0, 0.0)
            info = {**state.info, "steps": steps, "truncation": trunc, "th": th, "thdot": thdot}
            return state.replace(obs=self._obs(th, thdot), reward=-cost, done=trunc, metrics={"cost": cost},
                                 info=info)

        observation_size = property(lambda self: 3)
        action_size = property(lambda self: 1)
        backend = property(lambda self: "jax")

    return Pendulum()


def make_task(name: str) -> Any:
    """The env of a benchmark task name."""
    if name == "pendulum":
        return make_pendulum_env()
    if name == "mjx_pendulum":
        from brax.envs import get_environment

        from exojax.agents.wrappers import wrap_for_training

        return wrap_for_training(get_environment("inverted_pendulum", backend="mjx"), episode_length=1000)
    raise ValueError(f"unknown task {name!r}; known: pendulum, mjx_pendulum")


ALGOS = {
    "ddpg": {},  # the paper's algorithm
    # TD3 as rejax runs it: twin critics, target smoothing, actor + targets every 2nd update.
    "td3": {"twin_critics": True, "target_noise": 0.2, "target_noise_clip": 0.5, "policy_delay": 2},
}


def bench_one(env: Any, width: int, batch: int, envs: int, devices: list, iterations: int,
              layers: int = 3, algo: str = "ddpg") -> dict[str, float]:
    """Compile time and steady-state rates of one setting (one update per iteration)."""
    import jax

    from exojax.agents import ddpg

    n_dev = len(devices)
    num_envs = max(envs, n_dev)
    cfg = ddpg.Config.paper(actor_hidden=(width,) * layers, critic_hidden=(width,) * layers, num_envs=num_envs,
                            updates_per_iteration=1, batch_size=batch, buffer_size=100_000 // n_dev * n_dev,
                            warmup_steps=0, **ALGOS[algo])
    chunk = ddpg.make_train_chunk(env, cfg, iterations, devices=devices)
    state = ddpg.init(env, cfg, 0, devices=devices)
    jax.block_until_ready(state)
    t0 = time.perf_counter()
    state, m = chunk(state)  # compile + run
    jax.block_until_ready(m)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, m = chunk(state)  # same shapes: no retrace, steady state
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    iters = iterations
    return {"compile_s": first - dt, "env_steps_per_s": iters * num_envs / dt,
            "updates_per_s": iters / dt, "utd": cfg.utd, "num_envs": num_envs}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the agent benchmark."""
    parser.add_argument("--tasks", nargs="+", default=["pendulum", "mjx_pendulum"])
    parser.add_argument("--widths", nargs="+", type=int, default=[64, 256])
    parser.add_argument("--batches", nargs="+", type=int, default=[32, 256])
    parser.add_argument("--envs", nargs="+", type=int, default=[1, 16, 128], help="envs per iteration (UTD = 1/envs)")
    parser.add_argument("--devices", type=int, default=1, help="XLA devices to split envs/batch over")
    parser.add_argument("--iterations", type=int, default=200, help="iterations per timed chunk")
    parser.add_argument("--layers", type=int, default=3,
                        help="hidden layers per network (3 = the paper; 2 = the reference libraries' 256x256)")
    parser.add_argument("--algos", nargs="+", choices=sorted(ALGOS), default=["ddpg"])
    parser.add_argument("--reference-python", default=None, metavar="PY",
                        help="a Python with rejax installed: time rejax TD3 at the same settings (pendulum)")
    parser.add_argument("--reference-steps", type=int, default=4096,
                        help="rejax run length per env (doubled for the second timing)")


def run(quick: bool = False, timeout: float = 240.0, log=print, reference_python: str | None = None) -> str:
    """`exojax bench agent` section: the grid (a small one with quick) as a Markdown report.

    With `reference_python`: the references' setting instead (pendulum, 2 x 256, batch 256,
    1 / 16 / 128 envs, ddpg and td3) with rejax TD3 rows from that Python, same run.
    """
    argv = ["--tasks", "pendulum", "--widths", "256", "--batches", "256", "--envs", "1", "16"] if quick else []
    if reference_python:
        argv = ["--tasks", "pendulum", "--widths", "256", "--batches", "256", "--envs", "1", "16", "128",
                "--layers", "2", "--algos", "ddpg", "td3", "--iterations", "1000",
                "--reference-python", reference_python]
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return run_grid(parser.parse_args(argv), log=log)


def run_grid(args: argparse.Namespace, log=print) -> str:
    """Run the grid; log and return a Markdown table."""
    import jax

    devices = jax.devices()[: args.devices]
    if len(devices) < args.devices:
        raise ConfigError(f"--devices {args.devices}: only {len(devices)} XLA devices "
                          "(set --xla_force_host_platform_device_count before jax starts)")
    lines = [f"## Agent: updates/s and env steps/s (jax {jax.__version__}, {len(devices)} x "
             f"{devices[0].platform} device(s); {args.layers} hidden layers per network, 1 update per iteration)",
             "", "| library | algo | task | width | batch | envs | UTD | env steps/s | updates/s | compile s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    if args.reference_python:
        check_reference(args.reference_python)
    log("\n".join(lines))
    ratios: list[str] = []

    def emit(lib: str, algo: str, task: str, width: int, batch: int, r: dict[str, float]) -> None:
        n = int(r["num_envs"])
        utd = "1" if n == 1 else f"1/{n}"
        row = (f"| {lib} | {algo} | {task} | {width} | {batch} | {n} | {utd} | {r['env_steps_per_s']:,.0f} | "
               f"{r['updates_per_s']:,.0f} | {r['compile_s']:.1f} |")
        lines.append(row)
        log(row)

    for task in args.tasks:
        env = make_task(task)
        for width in args.widths:
            for batch in args.batches:
                for envs in args.envs:
                    ours = {}
                    for algo in args.algos:
                        ours[algo] = bench_one(env, width, batch, envs, devices, args.iterations, args.layers, algo)
                        emit("exojax", algo, task, width, batch, ours[algo])
                    if args.reference_python and task == "pendulum" and args.layers == 2:
                        ref = run_reference(args.reference_python, envs, width, batch,
                                            args.reference_steps * max(envs, 1))
                        ref["num_envs"] = envs
                        emit(ref["library"], "td3", "pendulum (gymnax)", width, batch, ref)
                        for algo, r in ours.items():
                            ratios.append(f"- width {width}, batch {batch}, {envs} envs: exojax {algo} / rejax td3 = "
                                          f"{r['env_steps_per_s'] / ref['env_steps_per_s']:.2f}")
    if ratios:
        lines += ["", "Ratios (env steps/s, same run):", *ratios]
        log("\n".join(["", "Ratios (env steps/s, same run):", *ratios]))
    return "\n".join(lines)


def check_reference(python: str) -> None:
    """Fail before any timing when `python` cannot run or cannot import rejax."""
    import subprocess

    try:
        proc = subprocess.run([python, "-c", "import rejax, gymnax"], capture_output=True, text=True)
    except OSError as err:
        raise ConfigError(f"--reference-python {python}: cannot run it ({err})") from None
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise ConfigError(f"--reference-python {python}: cannot import rejax / gymnax there ({last}); "
                          "see docs/benchmarks.md for the install line")


def run_reference(python: str, envs: int, width: int, batch: int, steps: int) -> dict[str, Any]:
    """rejax TD3 at one setting, timed by `rejax_reference.py` under `python` (a subprocess)."""
    import json
    import os
    import subprocess
    from pathlib import Path

    script = Path(__file__).with_name("rejax_reference.py")
    setting = json.dumps([{"envs": envs, "steps": steps, "width": width, "batch": batch}])
    # Same XLA flags as this process, so both libraries see the same devices and threads.
    proc = subprocess.run([python, str(script), setting], capture_output=True, text=True, env=dict(os.environ))
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise ConfigError(f"--reference-python {python}: {script.name} failed (exit {proc.returncode}):\n{tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point (the bench CLI dispatches here)."""
    parser = argparse.ArgumentParser(prog="exojax bench agent", description=HELP)
    add_arguments(parser)
    run_grid(parser.parse_args(argv))
    return 0


if __name__ == "__main__":
    from exojax.devices import configure_host_devices

    configure_host_devices()
    sys.exit(main())
