"""Physics benchmark: MJX steps/s of the exo model vs native MuJoCo on the same MJCF.

MJX: `jit(vmap(lax.scan(mjx.step)))` per XLA host device, the batch split over
`jax.local_devices()` in one SPMD program (one CPU device uses about one core); compile time is
reported separately. Native: a single-thread `mj_step` loop and `mujoco.rollout` with one
MjData per thread. Each MJX measurement runs in its own subprocess under a timeout (a
batch-1024 MJX run once hung here), so one hang costs one table cell, not the run.

Run: `exojax bench physics [--quick]` or `python -m exojax.bench.physics`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Callable

BATCHES = (1, 16, 64, 256, 1024)
QUICK_BATCHES = (1, 64, 256)
VARIANT_BATCH = 256
# name -> ModelConfig overrides; costs are measured at VARIANT_BATCH
VARIANTS: dict[str, dict] = {
    "default": {},
    "contacts off": {"contacts": False},
    "muscles off": {"muscles": False},
    "fixed pelvis": {"pelvis": "fixed"},
    "Newton 2 / ls 4": {"iterations": 2, "ls_iterations": 4},
    "Newton 1 / ls 4": {"iterations": 1, "ls_iterations": 4},
    "Euler": {"integrator": "Euler"},
    "no frictionloss": {"exo_frictionloss": (0.0, 0.0, 0.0)},
}
QUICK_VARIANTS = ("default", "contacts off", "Newton 2 / ls 4")


@dataclass
class MjxResult:
    """One MJX measurement (steps/s summed over the batch; compile seconds)."""

    batch: int
    devices: int
    steps_per_s: float
    compile_s: float
    finite: bool
    error: str = ""


def measure_mjx(overrides: dict, batch: int, nsteps: int, repeats: int = 2) -> MjxResult:
    """MJX physics steps/s for `batch` envs (in this process: jax must not be configured yet)."""
    import jax
    import numpy as np
    from exojax.parallel import ENVS, make_mesh, per_block, spec, spmd
    from mujoco import mjx

    from exojax.sim.model import ModelConfig, build_model

    model = build_model(ModelConfig(**overrides))
    devices = jax.local_devices()
    mx = mjx.put_model(model.mj_model, device=devices[0])
    ndev = len(devices) if batch % len(devices) == 0 and batch >= len(devices) else 1
    per = batch // ndev

    d0 = mjx.make_data(mx, device=devices[0])
    # small per-env spread of joint angles so the envs are not identical
    rng = np.random.default_rng(0)
    qpos = np.tile(np.asarray(d0.qpos), (ndev, per, 1))
    for s in ("r", "l"):
        qpos[..., model.qpos_joint[s]] += rng.normal(0, 0.05, size=(ndev, per, 3))
    ctrl = np.zeros((ndev, per, model.mj_model.nu), np.float32)
    for s in ("r", "l"):
        ctrl[..., model.exo_actuator[s]] = rng.normal(0, 10, size=(ndev, per, 3))
    # host numpy leaves (uncommitted): the program shards them over the devices itself
    batched = jax.tree.map(lambda x: np.array(np.broadcast_to(np.asarray(x), (ndev, per) + x.shape)), d0)
    batched = batched.replace(qpos=qpos.astype(np.float32), ctrl=ctrl)

    def per_device(d):
        def one(d):
            def body(d, _):
                return mjx.step(mx, d), None
            return jax.lax.scan(body, d, None, length=nsteps)[0]
        return jax.vmap(one)(d)

    fn = spmd(per_block(per_device), make_mesh(ndev, 1, devices[:ndev]), in_specs=spec(ENVS), out_specs=spec(ENVS))
    t0 = time.perf_counter()
    d = fn(batched)  # compile + first run; the output feeds back, so nothing recompiles
    jax.block_until_ready(d.qpos)
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        d = fn(d)
        jax.block_until_ready(d.qpos)
        best = min(best, time.perf_counter() - t0)
    compile_s = max(first - best, 0.0)
    finite = bool(np.isfinite(np.asarray(d.qpos)).all())
    return MjxResult(batch, ndev, batch * nsteps / best, compile_s, finite)


def measure_native(overrides: dict, batch: int, nsteps: int, threads: int = 2) -> dict[str, float]:
    """Native MuJoCo steps/s: single-thread mj_step loop, and mujoco.rollout over `threads`."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    from exojax.sim.model import ModelConfig, build_model

    model = build_model(ModelConfig(**overrides))
    m = model.mj_model
    d = mujoco.MjData(m)
    n_loop = max(nsteps, 2000)
    t0 = time.perf_counter()
    for _ in range(n_loop):
        mujoco.mj_step(m, d)
    single = n_loop / (time.perf_counter() - t0)

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    state0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    states = np.tile(state0, (batch, 1))
    datas = [mujoco.MjData(m) for _ in range(threads)]
    ctrl = np.zeros((batch, nsteps, m.nu))
    rollout.rollout(m, datas, states[:1], ctrl[:1, :10])  # warm-up
    t0 = time.perf_counter()
    rollout.rollout(m, datas, states, ctrl)
    multi = batch * nsteps / (time.perf_counter() - t0)
    return {"single": single, "rollout": multi}


def run_measurement(code: str, arg: dict, timeout: float) -> tuple[dict | None, str]:
    """Run `code` (after `import json, sys` and the host-device setup; it reads its argument as
    `json.loads(sys.argv[1])` and prints `RESULT <json>`) in a fresh interpreter on all host
    devices, under `timeout` seconds: (the result, "") or (None, what went wrong)."""
    env = dict(os.environ)
    env.setdefault("EXOJAX_HOST_DEVICES", str(os.cpu_count() or 1))
    code = "import json, sys\nfrom exojax.devices import configure_host_devices\nconfigure_host_devices()\n" + code
    try:
        out = subprocess.run([sys.executable, "-c", code, json.dumps(arg)], capture_output=True, text=True,
                             timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return None, f"timed out after {timeout:.0f} s"
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:]), ""
    tail = (out.stderr or out.stdout).strip().splitlines()[-1:] or ["no output"]
    return None, tail[0][:120]


def _mjx_subprocess(overrides: dict, batch: int, nsteps: int, timeout: float) -> MjxResult:
    """Run measure_mjx in a fresh interpreter with 2 host devices, under `timeout` seconds."""
    code = (
        "import dataclasses\n"
        "from exojax.bench.physics import measure_mjx\n"
        "a = json.loads(sys.argv[1])\n"
        "r = measure_mjx(a['overrides'], a['batch'], a['nsteps'])\n"
        "print('RESULT', json.dumps(dataclasses.asdict(r)))\n"
    )
    result, error = run_measurement(code, {"overrides": overrides, "batch": batch, "nsteps": nsteps}, timeout)
    if result is None:
        return MjxResult(batch, 0, float("nan"), float("nan"), False, error)
    return MjxResult(**result)


def _fmt(x: float) -> str:
    if x != x:  # NaN
        return "n/a"
    return f"{x / 1000:.1f} k" if x >= 1000 else f"{x:.0f}"


def run(quick: bool = False, timeout: float = 240.0, log=print) -> str:
    """Measure and return the Markdown report (also logged line by line while it runs)."""
    nsteps = 50 if quick else 200
    batches = QUICK_BATCHES if quick else BATCHES
    lines = [
        "## Physics: MJX vs native MuJoCo (exo model, default config)",
        "",
        f"{nsteps} physics steps per call (dt 5 ms, implicitfast, Newton 4 / ls 8 unless noted); "
        "MJX batch split over the host devices (one SPMD program); steps/s summed over the batch.",
        "",
        "| batch | MJX steps/s | MJX devices | MJX compile s | native rollout 2 threads steps/s | "
        "native 1-thread mj_step steps/s | MJX / rollout |",
        "|---|---|---|---|---|---|---|",
    ]
    log("\n".join(lines))
    for batch in batches:
        r = _mjx_subprocess({}, batch, nsteps, timeout)
        nat = measure_native({}, batch, nsteps)
        ratio = r.steps_per_s / nat["rollout"] if r.steps_per_s == r.steps_per_s else float("nan")
        note = f" ({r.error})" if r.error else ("" if r.finite else " (non-finite state!)")
        row = (f"| {batch} | {_fmt(r.steps_per_s)}{note} | {r.devices} | {r.compile_s:.1f} | "
               f"{_fmt(nat['rollout'])} | {_fmt(nat['single'])} | {ratio:.2f} |")
        lines.append(row)
        log(row)
    head = [
        "",
        f"### Variant costs at batch {VARIANT_BATCH}",
        "",
        "| variant | MJX steps/s | vs default | MJX compile s | native rollout steps/s | finite |",
        "|---|---|---|---|---|---|",
    ]
    lines += head
    log("\n".join(head))
    base = None
    for name in (QUICK_VARIANTS if quick else VARIANTS):
        ov = VARIANTS[name]
        r = _mjx_subprocess(ov, VARIANT_BATCH, nsteps, timeout)
        nat = measure_native(ov, VARIANT_BATCH, nsteps)
        if name == "default":
            base = r.steps_per_s
        rel = r.steps_per_s / base if base else float("nan")
        note = f" ({r.error})" if r.error else ""
        row = (f"| {name} | {_fmt(r.steps_per_s)}{note} | {rel:.2f}x | {r.compile_s:.1f} | "
               f"{_fmt(nat['rollout'])} | {'yes' if r.finite else 'NO'} |")
        lines.append(row)
        log(row)
    return "\n".join(lines)


def section_main(run_section: Callable[..., str], description: str, argv: list[str] | None) -> int:
    """Command line of one benchmark section module: `--quick`, `--timeout S` (seconds per MJX measurement)."""
    import argparse

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--timeout", type=float, default=240.0, help="seconds per MJX measurement")
    a = p.parse_args(argv)
    run_section(quick=a.quick, timeout=a.timeout)
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m exojax.bench.physics [--quick]`."""
    return section_main(run, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
