"""A training process killed with SIGKILL mid-run, then `exojax train --resume`: bitwise the uninterrupted run.

SIGKILL leaves no chance to clean up: the run folder keeps the dead process's lock
(`runs.LOCK`), `run.json` says it is still running, and the chunk in flight is lost. The
resumed process takes the stale lock over and continues from the newest checkpoint. The
subprocesses share the suite's compile cache, so only the first one compiles.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from exojax import cli, policy_write
from exojax.pipeline import runs

from eval_helpers import checkpoint_arrays

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
ARGS = ["--config", str(TINY), "--set", "train.num_env_steps=2400", "--progress", "lines"]  # 12 chunks
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "elapsed_s", "compile_s")
CLI = [sys.executable, "-c", "import sys; from exojax.cli import main; sys.exit(main())"]


def _env() -> dict[str, str]:
    cache = REPO / ".pytest_cache" / "jax"
    return dict(os.environ, EXOJAX_COMPILE_CACHE=str(cache), PYTHONUNBUFFERED="1")


def _checkpoints(run: Path) -> list[int]:
    ck = run / runs.CHECKPOINTS
    return sorted(int(p.name) for p in ck.iterdir() if p.name.isdigit()) if ck.is_dir() else []


def _rows(run: Path) -> list[dict]:
    path = run / runs.METRICS
    rows = runs.read_csv(path) if path.is_file() else []
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_is_bitwise_the_uninterrupted_run(tmp_path: Path):
    killed = tmp_path / "killed"
    log = (tmp_path / "killed.log").open("w")
    proc = subprocess.Popen([*CLI, "train", *ARGS, "--out", str(killed)], env=_env(), stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 1800
        while len(_checkpoints(killed)) < 2:  # two chunks saved: the third is in flight
            assert proc.poll() is None, (tmp_path / "killed.log").read_text()
            assert time.monotonic() < deadline, "no second checkpoint within 30 min"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()  # reaped: its pid is gone
        log.close()
    assert proc.returncode == -signal.SIGKILL
    lock = json.loads((killed / runs.LOCK).read_text())
    assert lock["pid"] == proc.pid  # the dead process's lock is still there
    assert runs.read_run_json(killed)["status"] != "complete"
    assert 2 <= len(_rows(killed)) < 12

    res = subprocess.run([*CLI, "train", "--resume", str(killed)], env=_env(), capture_output=True, text=True,
                         timeout=1800)
    assert res.returncode == 0, res.stdout + res.stderr
    assert not (killed / runs.LOCK).exists()
    assert "resumed from checkpoint" in (killed / runs.LOG).read_text()

    full = tmp_path / "full"
    assert cli.main(["train", *ARGS, "--out", str(full)]) == 0
    a, b = checkpoint_arrays(full), checkpoint_arrays(killed)
    assert len(a) == len(b) and all((x == y).all() and x.dtype == y.dtype for x, y in zip(a, b))
    assert _rows(full) == _rows(killed) and len(_rows(full)) == 12
    assert policy_write.same(full / runs.POLICY, killed / runs.POLICY)
    assert runs.read_run_json(killed)["status"] == "complete"
