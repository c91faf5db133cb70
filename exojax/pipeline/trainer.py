"""One training session in a run folder: fused chunks, metrics rows, progress, checkpoints, export.

The learning itself is `ddpg.init` + one compiled `ddpg.make_train_chunk` (iterations fused
under lax.scan, pmapped over the host devices); the host loop here only runs between chunks.
The chunk is compiled ahead of time (`lower().compile()`), so compile time is measured and
reported apart from training time. A resumed session restores the whole TrainState from
the newest checkpoint and continues with the same chunking: its final state is bitwise the
state of an uninterrupted run (replay buffer included; with train.save_buffer = false the
buffer restarts empty and the resumed run differs). With train.eval_every the validation
protocol runs between chunks (`exojax.pipeline.validation`); it changes nothing in the
training, and the best params of train.export = "best" are kept in the checkpoints.
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable, TextIO

from exojax import __version__
from exojax.config import ConfigError, to_dict
from exojax.experiment import ExperimentConfig, make_env, save_resolved, tracked_joints
from exojax.pipeline import metrics as mlib
from exojax.pipeline import policy_io
from exojax.pipeline import runs
from exojax.pipeline import tensorboard as tb
from exojax.pipeline.validation import VAL_CURVE


class _CurrentStderr:
    """Writes to whatever `sys.stderr` is when written to: a default argument bound to
    `sys.stderr` at import keeps a stream that a caller (a test's capture, a notebook) may
    have replaced and closed since."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


STDERR = _CurrentStderr()


class RunLog:
    """Timestamped lines to `train.log` (always) and to a stream (unless quiet)."""

    def __init__(self, path: Path, stream: TextIO | None = STDERR) -> None:
        self.path, self.stream = path, stream

    def __call__(self, msg: str, *, echo: bool = True) -> None:
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        with self.path.open("a") as fh:
            fh.write(f"{stamp}  {msg}\n")
        if echo and self.stream is not None:
            print(msg, file=self.stream, flush=True)


class Progress:
    """A tqdm bar (terminal) or periodic lines; `mode` = bar | lines | none | auto."""

    def __init__(self, mode: str, total: int, initial: int, log: RunLog) -> None:
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "lines"
        self.mode, self.log, self.bar = mode, log, None
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True, dynamic_ncols=True,
                            desc="env steps", file=sys.stderr)

    def update(self, steps: int, line: str, postfix: str) -> None:
        """Advance by `steps` env steps; the line always goes to train.log."""
        self.log(line, echo=self.mode == "lines")
        if self.bar is not None:
            self.bar.set_postfix_str(postfix, refresh=False)
            self.bar.update(steps)

    def close(self) -> None:
        """Finish the bar."""
        if self.bar is not None:
            self.bar.close()


@dataclasses.dataclass
class SessionResult:
    """What a session did."""

    run_dir: Path
    complete: bool
    env_steps: int
    total_env_steps: int
    chunks_run: int
    compile_s: float
    train_s: float


def enable_compile_cache() -> None:
    """Keep compiled programs on disk (EXOJAX_COMPILE_CACHE, default ~/.cache/exojax/xla; "off" disables).

    A second run of the same experiment then loads its MJX programs in seconds instead of
    compiling them again; a cache directory already configured (the test suite's) wins.
    """
    import os

    import jax

    path = os.environ.get("EXOJAX_COMPILE_CACHE", str(Path.home() / ".cache" / "exojax" / "xla"))
    if path.lower() in ("", "0", "off", "none") or jax.config.jax_compilation_cache_dir:
        return
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)


def check_devices(cfg: ExperimentConfig) -> int:
    """The XLA device count, after checking the batch sizes split evenly over it (before any folder is made)."""
    import jax

    n = jax.device_count()
    for name in ("num_envs", "batch_size", "buffer_size"):
        v = getattr(cfg.agent, name)
        if v % n:
            raise ConfigError(f"agent.{name} = {v} must be a multiple of the {n} XLA devices the batch is split "
                              f"over (change it, or set EXOJAX_HOST_DEVICES to a divisor)")
    return n


def plan(cfg: ExperimentConfig) -> tuple[int, int]:
    """(total iterations, iterations per chunk): num_env_steps rounded up to whole chunks.

    Whole chunks keep one compiled program for the whole run (a shorter last chunk would be
    a second MJX compile, tens of seconds on a CPU).
    """
    n = cfg.train.chunk_iterations
    per_chunk = n * cfg.agent.num_envs
    return math.ceil(cfg.train.num_env_steps / per_chunk) * n, n


def compile_chunk(chunk: Any, state: Any) -> tuple[Callable[[Any], Any], float]:
    """(callable, compile seconds): the chunk compiled ahead of time for `state`'s shapes."""
    t0 = time.perf_counter()
    compiled = chunk._fn.lower(state).compile()  # a TrainChunk wraps a jax.pmap: compile it ahead of time
    return compiled, time.perf_counter() - t0


def run_session(run_dir: Path, cfg: ExperimentConfig, *, resume: bool, require_checkpoint: bool = False,
                stop_after: int | None = None, progress: str | None = None, stream: TextIO | None = STDERR,
                argv: list[str] | None = None) -> SessionResult:
    """Train (or continue) the run in `run_dir` to `cfg.train.num_env_steps` (whole chunks).

    resume: continue from the newest checkpoint if there is one (require_checkpoint: refuse
    when there is none). stop_after: end this session after that many chunks (checkpointed;
    continue with resume). Writes config.toml, run.json, metrics.csv, train.log,
    checkpoints/ and, when training is complete, policy/ (and tensorboard/ with train.tensorboard;
    with train.eval_every also the val_* columns of metrics.csv and val_curve.png).
    """
    tb.require(cfg.train.tensorboard)  # before anything is written or compiled
    import jax
    import numpy as np

    from exojax.agents import ddpg
    from exojax.agents.ddpg.checkpoint import set_aside

    run_dir.mkdir(parents=True, exist_ok=True)
    ckdir = run_dir / runs.CHECKPOINTS
    log = RunLog(run_dir / runs.LOG, stream)
    joints = tracked_joints(cfg.env)
    columns = mlib.columns(joints, validation=cfg.train.eval_every > 0)
    n_dev = jax.device_count()
    info = runs.read_run_json(run_dir)
    if resume and info.get("devices") not in (None, n_dev):
        raise ConfigError(f"{run_dir} was trained on {info['devices']} XLA devices, this process has {n_dev}: "
                          f"run with EXOJAX_HOST_DEVICES={info['devices']} to resume it")
    have_ckpt = resume and ddpg.latest_step(ckdir) is not None
    if require_checkpoint and not have_ckpt:
        raise FileNotFoundError(f"no checkpoint in {ckdir}: nothing to resume (start the run again with "
                                f"`exojax train --config {run_dir / runs.CONFIG} --out NEW_FOLDER`)")
    if not (run_dir / runs.CONFIG).is_file():
        save_resolved(cfg, run_dir / runs.CONFIG)
    info.update({"exojax_version": __version__, "jax_version": jax.__version__, "devices": n_dev,
                 "platform": jax.devices()[0].platform, "status": "running",
                 "host": {"cpus": os.cpu_count(), "machine": platform.machine()}})
    info.setdefault("created", time.strftime("%Y-%m-%d %H:%M:%S"))
    info.setdefault("sessions", []).append({"started": time.strftime("%Y-%m-%d %H:%M:%S"),
                                            "argv": argv or sys.argv[1:], "resumed": have_ckpt})
    runs.write_run_json(run_dir, info)

    total_iters, n = plan(cfg)
    total_steps = total_iters * cfg.agent.num_envs
    log(f"exojax {__version__} train: run {run_dir} ({cfg.name}, seed {cfg.seed}), {n_dev} XLA "
        f"{jax.devices()[0].platform} device(s)")
    if total_steps != cfg.train.num_env_steps:
        log(f"num_env_steps {cfg.train.num_env_steps:,d} rounded up to {total_steps:,d} (whole chunks of "
            f"{n} iterations x {cfg.agent.num_envs} envs)")

    env = make_env(cfg.env)
    t0 = time.perf_counter()
    state = ddpg.init(env, cfg.agent, cfg.seed)
    jax.block_until_ready(state)
    init_s = time.perf_counter() - t0
    val = None
    if cfg.train.eval_every:
        from exojax.eval.validation import Validator
        from exojax.pipeline.validation import TrainingValidation

        val = TrainingValidation(cfg, env, Validator(cfg))
    rows: list[dict[str, Any]] = []
    if have_ckpt:
        state, meta = ddpg.restore(ckdir, state, warn=log)
        step = int(meta.get("step", ddpg.latest_step(ckdir)))
        if meta.get("config") is not None and meta["config"] != to_dict(cfg.agent):
            raise ConfigError(f"checkpoint {ckdir / str(step)} was written with another agent config than "
                              f"{run_dir / runs.CONFIG}")
        for moved in set_aside(ckdir, step):  # else they would count as the newest, and collide with new saves
            log(f"moved the damaged checkpoint aside to {moved}")
        if not meta.get("has_buffer", True):
            log("note: the checkpoint has no replay buffer (train.save_buffer = false): the resumed run "
                "refills it and will not match an uninterrupted run exactly")
        rows = [dict(r) for r in meta.get("metrics", [])]
        if val is not None:
            val.restore(ckdir, step, meta, ddpg.unreplicate(state.params))
        log(f"resumed from checkpoint {ckdir / str(step)} (env step {rows[-1]['env_steps'] if rows else 0:,d})")
    runs.write_csv(run_dir / runs.METRICS, rows, columns)  # drops rows after the checkpoint
    board = tb.MetricsBoard(run_dir, rows) if cfg.train.tensorboard else None
    done_iters = int(np.asarray(jax.device_get(state.iteration)).reshape(-1)[0])
    elapsed_before = float(rows[-1]["elapsed_s"]) if rows else 0.0

    if done_iters < total_iters:
        fn, compile_s = compile_chunk(ddpg.make_train_chunk(env, cfg.agent, n), state)
        log(f"compiled: env reset + init {init_s:.1f} s, train chunk ({n} iterations x {cfg.agent.num_envs} envs, "
            f"{cfg.agent.updates_per_iteration} updates each) {compile_s:.1f} s; compile time is kept out of the "
            "steps/s figures")
        if val is not None:
            log(f"validation every {cfg.train.eval_every:,d} env steps and at the end: {len(val.validator)} episodes "
                f"of {cfg.eval.validation_set} (compiled at the first one); exported policy: {cfg.train.export}")
    else:  # nothing left to train (a finished run continued): no chunk to compile
        fn, compile_s = None, 0.0
        log(f"training already complete ({total_steps:,d} env steps)")
    prog = Progress(progress or cfg.train.progress, total_steps, done_iters * cfg.agent.num_envs, log)
    chunks_run, train_s = 0, 0.0
    first_row = True
    try:
        while done_iters < total_iters and (stop_after is None or chunks_run < stop_after):
            steps_before = done_iters * cfg.agent.num_envs
            t1 = time.perf_counter()
            state, m = fn(state)
            hm = ddpg.host_metrics(m)  # blocks until the chunk is done
            dt = time.perf_counter() - t1
            done_iters += n
            chunks_run += 1
            train_s += dt
            chunk_no = done_iters // n
            row = mlib.chunk_row(hm, joints, chunk=chunk_no, iterations=n, num_envs=cfg.agent.num_envs,
                                 updates_per_iteration=cfg.agent.updates_per_iteration, wall_s=dt,
                                 elapsed_s=elapsed_before + train_s, compile_s=compile_s if first_row else None)
            first_row = False
            evaluated = val is not None and val.due(steps_before, done_iters * cfg.agent.num_envs,
                                                    final=done_iters >= total_iters)
            if evaluated:  # host copy of the params: the next chunk donates the state
                row.update(val.evaluate(ddpg.unreplicate(state.params), iteration=done_iters,
                                        env_steps=row["env_steps"]))
            rows.append(row)
            runs.append_csv(run_dir / runs.METRICS, row, columns)
            if board is not None:
                board.write(row)
            eta = train_s / chunks_run * ((total_iters - done_iters) // n)
            prog.update(n * cfg.agent.num_envs, mlib.progress_line(row, joints, total_steps, eta),
                        f"{row['env_steps_per_s']:,.0f} steps/s return {row['episode_return']:.1f}")
            if evaluated:
                log(val.line(row), echo=prog.mode == "lines")
                val.draw(rows, run_dir / VAL_CURVE)
            last = done_iters >= total_iters or (stop_after is not None and chunks_run >= stop_after)
            if chunk_no % cfg.train.checkpoint_every == 0 or last:
                ddpg.save(ckdir, state, config=cfg.agent, metrics=rows, keep=cfg.train.keep_checkpoints,
                          save_buffer=cfg.train.save_buffer, **(val.checkpoint_args() if val is not None else {}))
    except KeyboardInterrupt:
        prog.close()
        if board is not None:
            board.close()
        latest = ddpg.latest_step(ckdir)
        log(f"interrupted at env step {done_iters * cfg.agent.num_envs:,d}; newest checkpoint: "
            f"{'none' if latest is None else ckdir / str(latest)}; continue with `exojax train --resume {run_dir}`")
        _finish(run_dir, info, "interrupted", compile_s, init_s, train_s)
        raise
    prog.close()
    if board is not None:
        board.close()
    complete = done_iters >= total_iters
    rate = chunks_run * n * cfg.agent.num_envs / train_s if train_s > 0 else math.nan
    if chunks_run:
        log(f"session: {chunks_run} chunks, {chunks_run * n * cfg.agent.num_envs:,d} env steps in {train_s:.1f} s "
            f"({rate:,.0f} env steps/s) + compile {init_s + (compile_s if math.isfinite(compile_s) else 0):.1f} s")
    if complete:
        params = ddpg.unreplicate(state.params)
        env_steps = int(np.asarray(jax.device_get(state.env_steps)).reshape(-1)[0])
        step, selected = done_iters, None
        if val is not None:
            params, step, env_steps, selected = val.export_choice(params, done_iters, env_steps)
            if val.summary() is not None:
                info["export"] = val.summary()
        folder, what = policy_io.export_safely(params, cfg, env, run_dir / runs.POLICY, step=step,
                                               env_steps=env_steps, selected=selected)
        chosen = f", the best validation at env step {env_steps:,d}" if selected else ""
        log(f"policy {what}: {folder} (actor.npz + manifest.json{chosen})")
    else:
        log(f"stopped after {chunks_run} chunks (checkpointed); continue with `exojax train --resume {run_dir}`")
    _finish(run_dir, info, "complete" if complete else "stopped", compile_s, init_s, train_s)
    return SessionResult(run_dir, complete, done_iters * cfg.agent.num_envs, total_steps, chunks_run,
                         compile_s, train_s)


def _finish(run_dir: Path, info: dict[str, Any], status: str, compile_s: float, init_s: float,
            train_s: float) -> None:
    info["status"] = status
    info["sessions"][-1].update({"ended": time.strftime("%Y-%m-%d %H:%M:%S"), "status": status,
                                 "init_compile_s": round(init_s, 3),
                                 "chunk_compile_s": None if not math.isfinite(compile_s) else round(compile_s, 3),
                                 "train_s": round(train_s, 3)})
    runs.write_run_json(run_dir, info)
