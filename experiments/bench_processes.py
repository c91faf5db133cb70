"""Members per hour: a sweep in one process, the same sweep in two processes, and single runs one after another.

Every case trains the torque-drive experiment (`experiments/torque.toml`) for a shortened
num_env_steps with the replay buffer left out of the checkpoints, through the command line
users run (`exojax sweep ... --no-eval`, `exojax train`), with the compile cache off so each
command compiles what it runs. One case at a time, nothing else on the machine. The raw
figures (command wall time, and each folder's run.json: compile and training seconds) go to
docs/results/processes/runs.csv (and, as printed, to measure.log); the table goes into
docs/benchmarks.md between its `processes` markers.

    python experiments/bench_processes.py measure   # ~25 min on 2 cores
    python experiments/bench_processes.py table     # rewrite the table from runs.csv
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from exojax.tabular import read_csv, write_csv

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "results" / "processes"
DOC = REPO / "docs" / "benchmarks.md"
BEGIN, END = "<!-- processes:begin (experiments/bench_processes.py) -->", "<!-- processes:end -->"
STEPS = 32_000  # env steps per member: 5 chunks of 100 iterations x 64 envs
ROUNDS = 2  # every case once per round, the rounds one after another: the spread says how steady the machine was
FULL = 1_000_000  # the torque-drive experiment's env steps per member
SETS = ["--set", f"train.num_env_steps={STEPS}", "--set", "train.save_buffer=false", "--progress", "none"]
CLI = [sys.executable, "-c", "import sys; from exojax.cli import main; sys.exit(main())"]
# (case, command, seeds, processes): each process gets 2 / processes XLA devices (one per core)
CASES = [
    ("sweep2", "sweep", "0-1", 1),
    ("sweep2", "sweep", "0-1", 2),
    ("sweep4", "sweep", "0-3", 1),
    ("sweep4", "sweep", "0-3", 2),
    ("train", "train", "0-1", 1),
]


def _seeds(text: str) -> list[int]:
    lo, hi = text.split("-")
    return list(range(int(lo), int(hi) + 1))


def _env(devices: int) -> dict[str, str]:
    return dict(os.environ, EXOJAX_HOST_DEVICES=str(devices), EXOJAX_COMPILE_CACHE="off", PYTHONUNBUFFERED="1")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(args: list[str], processes: int, log: Path) -> None:
    """One command in `processes` processes of one jax.distributed run (or plainly, for one)."""
    devices = 2 // processes
    extra = [[]] if processes == 1 else [["--coordinator", f"127.0.0.1:{port}", "--num-processes", str(processes),
                                          "--process-id", str(i)] for port in [_free_port()]
                                         for i in range(processes)]
    procs = []
    for i, more in enumerate(extra):
        fh = log.with_suffix(f".{i}.log").open("w")
        procs.append(subprocess.Popen([*CLI, *args, *more], env=_env(devices), stdout=fh, stderr=subprocess.STDOUT))
    for p in procs:
        if p.wait() != 0:
            raise SystemExit(f"{' '.join(args)} failed: see {log.with_suffix('.0.log')}")


def _attempt(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())["attempts"][-1]


COLUMNS = ["round", "case", "command", "members", "processes", "devices_per_process", "env_steps_per_member",
           "command_wall_s", "compile_s", "train_s"]


def measure() -> None:
    """Run every case once per round; write runs.csv, measure.log and each folder's run.json."""
    rows = []
    work = Path(tempfile.mkdtemp(prefix="bench-processes-"))
    config = os.path.relpath(REPO / "experiments" / "torque.toml")  # run.json keeps argv: no machine path
    for rnd in range(1, ROUNDS + 1):
        for case, command, seeds, processes in CASES:
            name = f"{case}_{processes}proc"
            seed_list = _seeds(seeds)
            t0 = time.perf_counter()
            folders = []
            if command == "sweep":
                folder = work / f"{name}_r{rnd}"
                _run(["sweep", "--config", config, "--seeds", seeds, "--no-eval", *SETS, "--out", str(folder)],
                     processes, folder)
                folders.append(folder)
            else:  # that many single runs, one after another
                for s in seed_list:
                    folder = work / f"{name}_r{rnd}_seed{s}"
                    _run(["train", "--config", config, "--seed", str(s), *SETS, "--out", str(folder)], processes,
                         folder)
                    folders.append(folder)
            wall = time.perf_counter() - t0
            att = [_attempt(f) for f in folders]
            row = {"round": rnd, "case": name, "command": command, "members": len(seed_list),
                   "processes": processes, "devices_per_process": 2 // processes, "env_steps_per_member": STEPS,
                   "command_wall_s": round(wall, 1),
                   "compile_s": round(sum(a["init_compile_s"] + a["chunk_compile_s"] for a in att), 1),
                   "train_s": round(sum(a["train_s"] for a in att), 1)}
            rows.append(row)
            print(json.dumps(row), flush=True)
            with (OUT / "measure.log").open("a") as fh:  # every measurement as it was printed
                fh.write(json.dumps(row) + "\n")
            dest = OUT / f"round{rnd}"
            dest.mkdir(parents=True, exist_ok=True)
            for f in folders:
                shutil.copy2(f / "run.json", dest / (f.name.replace(f"_r{rnd}", "") + ".run.json"))
    write_csv(OUT / "runs.csv", rows, COLUMNS)
    (OUT / "machine.json").write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(),
                                                  "machine": platform.machine()}, indent=2) + "\n")
    shutil.rmtree(work)
    table()


def table() -> None:
    """The Markdown table of runs.csv (per case: the rounds' mean, and each round's ratio to its single runs),
    written into docs/benchmarks.md between the markers."""
    rows = read_csv(OUT / "runs.csv")
    names = list(dict.fromkeys(r["case"] for r in rows))
    per_run = {r["round"]: float(r["command_wall_s"]) / int(r["members"]) for r in rows if r["command"] == "train"}
    lines = ["| case | processes x devices | members | command wall s | compile s | training s | "
             "env steps/s (all members) | members / hour | wall per member vs single runs, each round | "
             "full-length members / hour |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        mine = [r for r in rows if r["case"] == name]
        first = mine[0]
        m, steps = int(first["members"]), int(first["env_steps_per_member"])
        mean = lambda key, mine=mine: sum(float(r[key]) for r in mine) / len(mine)  # noqa: E731
        wall, train = mean("command_wall_s"), mean("train_s")
        full = m * 3600 / (wall - train + train * FULL / steps)  # start-up, compile and export once per command
        ratios = " / ".join(f"{float(r['command_wall_s']) / m / per_run[r['round']]:.2f}" for r in mine)
        what = (f"`exojax {first['command']}` x {m}, one after another" if first["command"] == "train"
                else f"`exojax sweep --seeds 0-{m - 1}`")
        lines.append(f"| {what} | {first['processes']} x {first['devices_per_process']} | {m} | {wall:.0f} | "
                     f"{mean('compile_s'):.0f} | {train:.0f} | {m * steps / train:,.0f} | {m * 3600 / wall:.1f} | "
                     f"{ratios} | {full:.1f} |")
    text = DOC.read_text()
    start, stop = text.index(BEGIN) + len(BEGIN), text.index(END)
    DOC.write_text(text[:start] + "\n" + "\n".join(lines) + "\n" + text[stop:])
    print("\n".join(lines))


if __name__ == "__main__":
    measure() if sys.argv[1:] == ["measure"] else table()
