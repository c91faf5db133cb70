"""Several processes (jax.distributed on loopback, CPU collectives through gloo) train what one process trains.

`exojax sweep` / `exojax train` with --coordinator / --num-processes / --process-id: two
processes with one XLA device each form the same 2-device mesh as one process with two
devices, so the programs, and every number they produce, are the same:
- a sweep of 2 members places one member on each device (no collectives): each process
  trains its own member;
- a single run splits its envs and replay buffer over the two devices, so every gradient
  update averages over both processes (a gloo all-reduce).
Process 0 writes the folder; the orbax checkpoints hold both processes' shards.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exojax.pipeline import runs

from eval_helpers import checkpoint_arrays

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
CLI = [sys.executable, "-c", "import sys; from exojax.cli import main; sys.exit(main())"]
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "elapsed_s", "compile_s")
TIMEOUT = 600  # s per command: a process whose partner died waits for it until then


def _env(devices: int) -> dict[str, str]:
    cache = REPO / ".pytest_cache" / "jax" / f"processes-{devices}"
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "host_platform_device_count" not in f)
    return dict(os.environ, EXOJAX_COMPILE_CACHE=str(cache), EXOJAX_HOST_DEVICES=str(devices), XLA_FLAGS=flags,
                PYTHONUNBUFFERED="1")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], n: int, logs: Path) -> list[subprocess.Popen]:
    """The same command in n processes (one XLA device each) of one jax.distributed run."""
    port = _free_port()
    procs = []
    for i in range(n):
        log = (logs / f"process{i}.log").open("w")
        procs.append(subprocess.Popen([*CLI, *args, "--coordinator", f"127.0.0.1:{port}", "--num-processes", str(n),
                                       "--process-id", str(i)], env=_env(1), stdout=log, stderr=subprocess.STDOUT))
    return procs


def _finish(procs: list[subprocess.Popen], logs: Path) -> None:
    """Wait for every process; all must succeed (else kill the rest and show the logs)."""
    try:
        for p in procs:
            p.wait(timeout=TIMEOUT)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    text = "\n".join(f"--- {f.name}\n{f.read_text()[-3000:]}" for f in sorted(logs.glob("process*.log")))
    assert all(p.returncode == 0 for p in procs), text


def _in_processes(args: list[str], n: int, logs: Path) -> None:
    logs.mkdir(parents=True, exist_ok=True)
    _finish(_start(args, n, logs), logs)


def _one_process(args: list[str]) -> None:
    res = subprocess.run([*CLI, *args], env=_env(2), capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]


def _rows(run: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in runs.read_csv(run / runs.METRICS)]


def _same_policy(a: Path, b: Path) -> None:
    x, y = np.load(a / runs.POLICY / "actor.npz"), np.load(b / runs.POLICY / "actor.npz")
    assert sorted(x.files) == sorted(y.files)
    for k in x.files:
        assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), k


def test_two_process_sweep_is_bitwise_the_one_process_sweep(tmp_path: Path):
    args = ["sweep", "--config", str(TINY), "--seeds", "0-1", "--no-eval", "--progress", "none"]
    one, two = tmp_path / "one", tmp_path / "two"
    _one_process([*args, "--out", str(one)])
    _in_processes([*args, "--out", str(two)], 2, tmp_path / "logs")
    info = runs.read_run_json(two)
    assert info["processes"] == 2 and info["devices"] == 2 and info["status"] == "complete"
    assert info["mesh"] == {"env_shards": 1, "member_groups": 2}  # one member per device
    assert runs.read_run_json(one)["mesh"] == info["mesh"]
    for k in ("0", "1"):
        _same_policy(one / runs.MEMBERS / k, two / runs.MEMBERS / k)
        assert _rows(one / runs.MEMBERS / k) == _rows(two / runs.MEMBERS / k)
        a, b = checkpoint_arrays(one / runs.MEMBERS / k), checkpoint_arrays(two / runs.MEMBERS / k)
        assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    # process 1 wrote nothing of its own: one log, one lock-free folder
    assert (two / runs.SWEEP_LOG).read_text().count("exojax") >= 1 and not (two / runs.LOCK).exists()


def _checkpoints(run: Path) -> list[int]:
    ck = run / runs.CHECKPOINTS
    return sorted(int(p.name) for p in ck.iterdir() if p.name.isdigit()) if ck.is_dir() else []


@pytest.mark.slow
def test_two_process_run_killed_and_resumed_is_bitwise_the_one_process_run(tmp_path: Path):
    """Both processes of a run SIGKILLed after its second checkpoint, resumed by two processes again."""
    args = ["--config", str(TINY), "--set", "train.num_env_steps=2400", "--progress", "lines"]  # 12 chunks
    killed, full = tmp_path / "killed", tmp_path / "full"
    logs = tmp_path / "logs-killed"
    logs.mkdir()
    procs = _start(["train", *args, "--out", str(killed)], 2, logs)
    try:
        deadline = time.monotonic() + TIMEOUT
        while len(_checkpoints(killed)) < 2:  # two chunks saved: the third is in flight
            assert all(p.poll() is None for p in procs), (logs / "process0.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "no second checkpoint in time"
            time.sleep(0.05)
    finally:
        for p in procs:
            p.send_signal(signal.SIGKILL)
            p.wait()
    assert runs.read_run_json(killed)["status"] != "complete"
    _in_processes(["train", "--resume", str(killed)], 2, tmp_path / "logs-resumed")
    assert "resumed from checkpoint" in (killed / runs.LOG).read_text()
    _one_process(["train", *args, "--out", str(full)])
    _same_policy(full, killed)
    assert _rows(full) == _rows(killed)
    a, b = checkpoint_arrays(full), checkpoint_arrays(killed)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
