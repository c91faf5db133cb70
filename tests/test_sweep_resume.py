"""`exojax sweep` checkpoints as it goes and `--resume DIR` continues it bitwise; folders are never clobbered.

The refusals need no training (hand-written sweep folders). The bitwise test trains the tiny
sweep (experiments/tiny.toml, 2 seeds, 4 chunks) once uninterrupted and once stopped after
2 chunks, "crashed" (its newest checkpoint deleted, as if the process died before writing
it) and resumed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from exojax import __version__, cli, policy_write
from exojax.experiment import load_experiment, save_resolved
from exojax.pipeline import runs
from exojax.pipeline.sweep_folder import SweepSpec
from exojax.pipeline.sweep_grid import members_of

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "elapsed_s", "compile_s")


def _fake_sweep(folder: Path, *, seeds: tuple[int, ...] = (0, 1), status: str = "interrupted") -> Path:
    """A sweep folder as `exojax sweep` leaves it (sweep.toml, run.json), without training anything."""
    cfg = load_experiment(TINY).replace(exojax_version=__version__)
    spec = SweepSpec(cfg=cfg, seeds=seeds, grid=(), stages=(1,), evaluate=True, ensemble=False)
    folder.mkdir(parents=True)
    save_resolved(cfg, folder / runs.SWEEP_CONFIG)
    runs.write_run_json(folder, {**spec.settings(), "members": members_of(seeds, []), "status": status})
    return folder


def _listing(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_resume_refuses_what_is_not_an_unfinished_sweep(tmp_path: Path, capsys):
    assert cli.main(["sweep", "--resume", str(tmp_path / "absent")]) == 2
    assert f"sweep folder {tmp_path / 'absent'} does not exist" in capsys.readouterr().err

    run = tmp_path / "a-run"
    run.mkdir()
    save_resolved(load_experiment(TINY), run / runs.CONFIG)
    assert cli.main(["sweep", "--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"{run} is not an exojax sweep folder (sweep.toml missing)" in err and "exojax train --resume" in err

    done = _fake_sweep(tmp_path / "done", status="complete")
    before = _listing(done)
    assert cli.main(["sweep", "--resume", str(done)]) == 2
    assert f"{done} holds a complete sweep: nothing to resume" in capsys.readouterr().err
    assert _listing(done) == before

    open_sweep = _fake_sweep(tmp_path / "open")
    assert cli.main(["sweep", "--resume", str(open_sweep), "--seeds", "0-2", "--no-eval"]) == 2
    assert "--seeds, --no-eval do not apply" in capsys.readouterr().err

    assert cli.main(["sweep", "--resume", str(open_sweep)]) == 2  # killed before its first checkpoint
    err = capsys.readouterr().err
    assert f"no checkpoint in {open_sweep / runs.CHECKPOINTS}: nothing to resume" in err
    assert runs.read_run_json(open_sweep)["status"] == "interrupted"


def test_out_refuses_another_sweep_a_complete_one_and_other_files(tmp_path: Path, capsys):
    other = _fake_sweep(tmp_path / "other")
    before = _listing(other)
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-2", "--out", str(other)]) == 2
    err = capsys.readouterr().err
    assert f"--out {other} already holds a different sweep (--seeds: [0, 1] -> [0, 1, 2])" in err
    assert f"exojax sweep --resume {other}" in err
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--set", "agent.tau=0.01",
                     "--out", str(other)]) == 2
    assert "agent.tau: 0.005 -> 0.01" in capsys.readouterr().err
    assert _listing(other) == before

    done = _fake_sweep(tmp_path / "done", status="complete")
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--out", str(done)]) == 2
    assert f"--out {done} already holds this sweep, complete" in capsys.readouterr().err

    files = tmp_path / "files"
    files.mkdir()
    (files / "notes.txt").write_text("mine\n")
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--out", str(files)]) == 2
    assert "not empty and holds no exojax sweep" in capsys.readouterr().err
    assert _listing(files) == {"notes.txt": b"mine\n"}


def _sweep_arrays(folder: Path) -> list[np.ndarray]:
    """Every array of the newest checkpoint of a sweep's whole stacked train state."""
    from exojax.agents import ddpg
    from exojax.experiment import make_env

    cfg = load_experiment(folder / runs.SWEEP_CONFIG)
    info = runs.read_run_json(folder)
    env = make_env(cfg.env)
    template = jax.eval_shape(lambda: ddpg.init_sweep(env, cfg.agent, info["seeds"]))
    state, _ = ddpg.restore(folder / runs.CHECKPOINTS, template)
    return [np.asarray(x) for x in jax.tree.leaves(state) if isinstance(x, jax.Array)]


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))


@pytest.mark.slow
def test_stopped_crashed_and_resumed_sweep_equals_the_uninterrupted_one_bitwise(tmp_path: Path):
    from eval_helpers import checkpoint_arrays

    base = ["sweep", "--config", str(TINY), "--seeds", "0-1", "--no-eval", "--progress", "lines"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert cli.main([*base, "--out", str(full)]) == 0
    assert cli.main([*base, "--out", str(part), "--stop-after", "2"]) == 0
    info = runs.read_run_json(part)
    assert info["status"] == "stopped"
    ck = part / runs.CHECKPOINTS
    assert sorted(int(p.name) for p in ck.iterdir() if p.name.isdigit()) == [50, 100]  # one per chunk
    for k in range(2):  # metrics.csv rows are written as the sweep goes
        assert [int(r["env_steps"]) for r in runs.read_csv(part / "members" / str(k) / runs.METRICS)] == [200, 400]
    shutil.rmtree(ck / "100")  # the crash: chunk 2's rows were written, its checkpoint not
    assert cli.main(["sweep", "--resume", str(part)]) == 0

    info = runs.read_run_json(part)
    assert info["status"] == "complete" and [s["resumed"] for s in info["attempts"]] == [False, True]
    assert "resumed from checkpoint" in (part / runs.SWEEP_LOG).read_text()
    assert _same(_sweep_arrays(full), _sweep_arrays(part))
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    for k in range(2):
        a, b = full / "members" / str(k), part / "members" / str(k)
        assert _same(checkpoint_arrays(a), checkpoint_arrays(b))
        assert policy_write.same(a / runs.POLICY, b / runs.POLICY)
        ra, rb = runs.read_csv(a / runs.METRICS), runs.read_csv(b / runs.METRICS)
        assert [int(r["env_steps"]) for r in rb] == [200, 400, 600, 800]
        assert strip(ra) == strip(rb)  # chunk 2's orphan rows were dropped and recomputed identically
    assert runs.read_csv(full / "members.csv") == runs.read_csv(part / "members.csv")
    # the members differ: the comparison above is not between two copies of one seed
    assert not _same(checkpoint_arrays(full / "members" / "0"), checkpoint_arrays(full / "members" / "1"))


def test_sigterm_during_training_records_an_interrupted_sweep(tmp_path: Path, monkeypatch, capsys):
    """SIGTERM (a batch scheduler's stop) takes the Ctrl-C path: run.json "interrupted", how to resume, exit 130."""
    import os
    import signal
    import time

    from exojax.agents import ddpg
    from exojax.pipeline import training_attempt

    class Killed:  # the host loop, stopped by the scheduler before its first chunk ends
        def __init__(self, chunk, state, **kw) -> None:
            self.state, self.done_iters, self.chunks_run, self.train_s, self.cpu_s = state, 0, 0, 0.0, 0.0

        def __iter__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here, on the main thread
            yield from ()

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(ddpg, "run_chunks", Killed)
    monkeypatch.setattr(training_attempt, "compile_chunk", lambda chunk, state: (None, 0.0))  # nothing runs: no compile
    out = tmp_path / "killed"
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--no-eval", "--out", str(out)]) == 130
    info = runs.read_run_json(out)
    assert info["status"] == "interrupted" and info["attempts"][-1]["status"] == "interrupted"
    assert f"continue with `exojax sweep --resume {out}`" in capsys.readouterr().err
    assert not (out / runs.LOCK).exists() and signal.getsignal(signal.SIGTERM) is before
