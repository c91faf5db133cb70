"""One training attempt in a folder, for `exojax train` (one run) and `exojax sweep` (its members at once).

A `TrainingAttempt` is one process's training of the members of a folder: a single run (`stacked = False`: the state of
`ddpg.init`, the folder is the run folder) or the members of a sweep (`stacked = True`: the
state of `ddpg.init_sweep`, leaves (env shards, members, ...), one compiled program; the folder
holds `checkpoints/` of the whole stacked state and `members/<k>/`). The chunks run in the
agents' host loop (`ddpg.run_chunks`); between chunks the attempt writes each member's
metrics.csv row (and TensorBoard events, validation fields and val_curve.png), the progress
line and, every `train.checkpoint_every` chunks, one orbax checkpoint of the folder. A resumed
attempt restores the whole state from the newest intact checkpoint, drops the metrics rows
written after it and continues with the same chunking: bitwise the state and rows of an
uninterrupted run (timing columns apart). Ctrl-C (and SIGTERM, through the CLI) records
run.json status "interrupted" and says how to resume; `stop_after` ends an attempt early
("stopped"). The caller exports and records "complete" (`finish`). Each attempt is one entry
of run.json's `attempts` list (started, argv, resumed, ended, status, timings).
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
from exojax.experiment import ExperimentConfig, tracked_joints
from exojax.pipeline import metrics as mlib
from exojax.pipeline import runs
from exojax.pipeline import tensorboard as tb
from exojax.pipeline.validation import VAL_CURVE


def agent_config_matches(saved: dict[str, Any], agent: Any) -> bool:
    """Whether a checkpoint's saved agent config (`to_dict` of it) is `agent`.

    Keys the saved one lacks (agent fields added after it was written) count as their
    defaults: an option off by default is bitwise the run without it, so the run continues.
    """
    return {**to_dict(type(agent)()), **saved} == to_dict(agent)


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
    """Timestamped lines to a log file (always) and to a stream (unless quiet); silent on processes 1.. of a
    multi-process run (`runs.writes_here`)."""

    def __init__(self, path: Path, stream: TextIO | None = STDERR) -> None:
        self.path, self.stream = path, stream
        self.enabled = runs.writes_here()

    def __call__(self, msg: str, *, echo: bool = True) -> None:
        if not self.enabled:
            return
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
        """Advance by `steps` env steps; the line always goes to the log file."""
        self.log(line, echo=self.mode == "lines")
        if self.bar is not None:
            self.bar.set_postfix_str(postfix, refresh=False)
            self.bar.update(steps)

    def close(self) -> None:
        """Finish the bar."""
        if self.bar is not None:
            self.bar.close()


def cpu_percent(cpu_s: float, wall_s: float) -> float:
    """CPU time over wall time in percent (100 per busy core); NaN without wall time."""
    return 100.0 * cpu_s / wall_s if wall_s > 0 else math.nan


@dataclasses.dataclass(frozen=True)
class AttemptResult:
    """What a training attempt did."""

    run_dir: Path
    complete: bool
    env_steps: int
    total_env_steps: int
    chunks_run: int
    compile_s: float
    train_s: float
    init_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class Member:
    """One run folder an attempt trains (a single run, or one sweep member): its rows grow as it trains."""

    dir: Path
    cfg: ExperimentConfig
    val: Any = None  # exojax.pipeline.validation.TrainingValidation with train.eval_every > 0
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)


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
    compiled = chunk._fn.lower(state).compile()  # a TrainChunk wraps a jitted SPMD program: compile it ahead
    return compiled, time.perf_counter() - t0


def member_tree(tree: Any, i: int, stacked: bool) -> Any:
    """Member i's part of an (env shards[, members], ...) pytree: the (env shards, ...) layout of a single run,
    on every device (a member placed on one device, or on another process's, becomes readable everywhere)."""
    from exojax.parallel import take_member

    return take_member(tree, i) if stacked else tree


class TrainingAttempt:
    """Trains `members` in `root` (one run folder, or a sweep folder); see the module docstring."""

    def __init__(self, root: Path, cfg: ExperimentConfig, members: list[Member], env: Any, *, stacked: bool,
                 log: RunLog, command: str, info: dict[str, Any]) -> None:
        """cfg: the shared config (a sweep's base config); command: "train" or "sweep", for the resume hints;
        info: run.json as read (plus the caller's fields), rewritten as the attempt goes."""
        self.root, self.cfg, self.members, self.env = root, cfg, members, env
        self.stacked, self.log, self.command, self.info = stacked, log, command, info
        self.ckdir = root / runs.CHECKPOINTS
        self.joints = tracked_joints(cfg.env)
        self.columns = mlib.columns(self.joints, validation=cfg.train.eval_every > 0)
        self.init_s = self.compile_s = self.train_s = self.cpu_s = 0.0
        self.chunks_run = self.done_iters = 0
        self.resumed = False
        self.writer = runs.writes_here()  # processes 1.. of a multi-process run train, and write nothing

    # -- start: run.json, init, restore ------------------------------------------------------------
    def start(self, *, resume: bool, require_checkpoint: bool, argv: list[str] | None, header: str,
              restart_hint: str) -> Any:
        """Record the attempt in run.json, make the initial state and restore the newest checkpoint (resume)."""
        import jax

        from exojax.agents import ddpg

        n_dev = jax.device_count()
        if resume and self.info.get("devices") not in (None, n_dev):
            raise ConfigError(f"{self.root} was trained on {self.info['devices']} XLA devices, this process has "
                              f"{n_dev}: run with EXOJAX_HOST_DEVICES={self.info['devices']} to resume it")
        self.resumed = resume and ddpg.latest_step(self.ckdir) is not None
        if require_checkpoint and not self.resumed:
            raise FileNotFoundError(f"no checkpoint in {self.ckdir}: nothing to resume ({restart_hint})")
        self.member_groups = self._member_groups(resume, n_dev)
        self.info.update({"exojax_version": __version__, "jax_version": jax.__version__, "devices": n_dev,
                          "processes": jax.process_count(),
                          "mesh": {"env_shards": n_dev // self.member_groups, "member_groups": self.member_groups},
                          "platform": jax.devices()[0].platform, "status": "running",
                          "host": {"cpus": os.cpu_count(), "machine": platform.machine()}})
        self.info.setdefault("created", time.strftime("%Y-%m-%d %H:%M:%S"))
        self.info.setdefault(runs.ATTEMPTS, []).append({"started": time.strftime("%Y-%m-%d %H:%M:%S"),
                                                     "argv": argv or sys.argv[1:], "resumed": self.resumed})
        self._write_run_json()
        self.total_iters, self.n = plan(self.cfg)
        self.total_steps = self.total_iters * self.cfg.agent.num_envs
        self.log(header)
        if self.total_steps != self.cfg.train.num_env_steps:
            self.log(f"num_env_steps {self.cfg.train.num_env_steps:,d} rounded up to {self.total_steps:,d} (whole "
                     f"chunks of {self.n} iterations x {self.cfg.agent.num_envs} envs)")
        t0 = time.perf_counter()
        if self.stacked:
            hp = {k: [getattr(m.cfg.agent, k) for m in self.members] for k in self.cfg.agent.sweepable}
            state = ddpg.init_sweep(self.env, self.cfg.agent, [m.cfg.seed for m in self.members], hp,
                                    member_groups=self.member_groups)
        else:
            state = ddpg.init(self.env, self.cfg.agent, self.cfg.seed)
        jax.block_until_ready(state)
        self.init_s = time.perf_counter() - t0
        if self.resumed:
            state = self._restore(state)
        self.done_iters = ddpg.iteration_of(state)
        for m in self.members:
            if self.writer:
                runs.write_csv(m.dir / runs.METRICS, m.rows, self.columns)  # drops rows after the checkpoint
        return state

    def _write_run_json(self) -> None:
        if self.writer:
            runs.write_run_json(self.root, self.info)

    def _member_groups(self, resume: bool, n_dev: int) -> int:
        """How many device groups the members are spread over (1 for a single run): a resumed folder keeps its
        own (a sweep recorded before members were placed on devices split every member over all of them)."""
        from exojax.parallel import member_shards

        if not self.stacked:
            return 1
        if resume and self.info.get("devices") is not None:
            return int(self.info.get("mesh", {}).get("member_groups", 1))
        return member_shards(len(self.members), n_dev)

    def _restore(self, state: Any) -> Any:
        from exojax.agents import ddpg
        from exojax.agents.ddpg.checkpoint import set_aside

        state, meta = ddpg.restore(self.ckdir, state, warn=self.log)
        step = int(meta.get("step", ddpg.latest_step(self.ckdir)))
        if meta.get("config") is not None and not agent_config_matches(meta["config"], self.cfg.agent):
            raise ConfigError(f"checkpoint {self.ckdir / str(step)} was written with another agent config than "
                              f"{self.root / (runs.SWEEP_CONFIG if self.stacked else runs.CONFIG)}")
        for moved in set_aside(self.ckdir, step):  # else they would count as the newest, and collide with new saves
            self.log(f"moved the damaged checkpoint aside to {moved}")
        if not meta.get("has_buffer", True):
            self.log("note: the checkpoint has no replay buffer (train.save_buffer = false): the resumed run "
                     "refills it and will not match an uninterrupted run exactly")
        rows = [dict(r) for r in meta.get("metrics", [])]
        for i, m in enumerate(self.members):
            m.rows[:] = [{k: v for k, v in r.items() if k != "member"} for r in rows
                         if not self.stacked or r.get("member") == i]
            if m.val is not None:
                template = ddpg.unreplicate(member_tree(state.params, i, self.stacked))
                m.val.restore(self.ckdir, step, meta, template, name=self._extra(i))
        env_steps = self.members[0].rows[-1]["env_steps"] if self.members[0].rows else 0
        self.log(f"resumed from checkpoint {self.ckdir / str(step)} (env step {env_steps:,d})")
        return state

    def _extra(self, i: int) -> str:
        return f"best_{i}" if self.stacked else "best"

    def save(self, state: Any) -> None:
        """One orbax checkpoint of the folder: the state, every member's rows and best params so far."""
        from exojax.agents import ddpg

        rows = [({"member": i} if self.stacked else {}) | r for i, m in enumerate(self.members) for r in m.rows]
        extras: dict[str, Any] = {}
        extra_meta: dict[str, Any] = {}
        for i, m in enumerate(self.members):
            if m.val is not None:
                args = m.val.checkpoint_args(self._extra(i))
                extras.update(args["extras"])
                extra_meta.update(args["extra_meta"])
        ddpg.save(self.ckdir, state, config=self.cfg.agent, metrics=rows, keep=self.cfg.train.keep_checkpoints,
                  save_buffer=self.cfg.train.save_buffer, extras=extras or None, extra_meta=extra_meta or None)

    # -- the host loop ---------------------------------------------------------------------------------
    def train(self, state: Any, *, stop_after: int | None = None, progress: str | None = None) -> tuple[Any, bool]:
        """Train to the end (or `stop_after` chunks); (final state, complete). Ctrl-C: "interrupted", re-raised.

        The caller then exports what it trained and records the status (`finish`).
        """
        import jax

        from exojax.agents import ddpg

        cfg, n, k = self.cfg, self.n, len(self.members)
        done = ddpg.iteration_of(state)
        if done < self.total_iters:
            if self.stacked:
                chunk = ddpg.make_sweep_chunk(self.env, cfg.agent, n, members=k, member_groups=self.member_groups)
            else:
                chunk = ddpg.make_train_chunk(self.env, cfg.agent, n)
            fn, self.compile_s = compile_chunk(chunk, state)
            what = f"{'sweep' if self.stacked else 'train'} chunk ({n} iterations x {cfg.agent.num_envs} envs" + \
                   (f" x {k} members" if self.stacked else "") + f", {cfg.agent.updates_per_iteration} updates each)"
            self.log(f"compiled: env reset + init {self.init_s:.1f} s, {what} {self.compile_s:.1f} s; compile time "
                     "is kept out of the steps/s figures")
            val = self.members[0].val
            if val is not None:
                self.log(f"validation every {cfg.train.eval_every:,d} env steps and at the end: {len(val.validator)} "
                         f"episodes of {cfg.eval.validation_set}{' per member' if self.stacked else ''} (compiled "
                         f"at the first one); exported {'policies' if self.stacked else 'policy'}: "
                         f"{cfg.train.export}")
        else:  # nothing left to train (a finished run continued): no chunk to compile
            fn = None
            self.log(f"training already complete ({self.total_steps:,d} env steps)")
        prog = Progress(progress or cfg.train.progress, self.total_steps * k, done * cfg.agent.num_envs * k, self.log)
        boards = [tb.MetricsBoard(m.dir, m.rows) for m in self.members] if cfg.train.tensorboard and self.writer \
            else []
        elapsed_before = float(self.members[0].rows[-1]["elapsed_s"]) if self.members[0].rows else 0.0
        loop = ddpg.run_chunks(lambda _: fn, state, total_iters=self.total_iters, chunk_iters=n,
                               checkpoint_every=cfg.train.checkpoint_every, stop_after=stop_after)
        try:
            for hm, tick in loop:
                rows = self._rows(loop.state, hm, tick, elapsed_before, boards, prog.mode)
                prog.update(n * cfg.agent.num_envs * k, *self._line(rows, hm, tick))
                if tick.checkpoint:
                    self.save(loop.state)
        except KeyboardInterrupt:
            self._close(prog, boards)
            if jax.process_count() == 1:
                latest = ddpg.latest_step(self.ckdir)
                newest = "none" if latest is None else str(self.ckdir / str(latest))
            else:  # one process of several may be interrupted alone: no collective (the others may be gone)
                newest = f"the newest in {self.ckdir}"
            self.log(f"interrupted at env step {loop.done_iters * cfg.agent.num_envs:,d}; newest checkpoint: "
                     f"{newest}; continue with `exojax {self.command} --resume {self.root}`")
            self.finish("interrupted", loop.chunks_run, loop.train_s, loop.cpu_s)
            raise
        self._close(prog, boards)
        jax.block_until_ready(loop.state)
        self.chunks_run, self.train_s, self.cpu_s = loop.chunks_run, loop.train_s, loop.cpu_s
        steps = loop.chunks_run * n * cfg.agent.num_envs * k
        if loop.chunks_run:
            rate = steps / loop.train_s if loop.train_s > 0 else math.nan
            every = " (all members)" if self.stacked else ""
            self.log(f"this attempt: {loop.chunks_run} chunks, {steps:,d} env steps{every} in {loop.train_s:.1f} s "
                     f"({rate:,.0f} env steps/s, CPU {cpu_percent(loop.cpu_s, loop.train_s):.0f} %) + compile "
                     f"{self.init_s + self.compile_s:.1f} s")
        self.done_iters = loop.done_iters
        complete = loop.done_iters >= self.total_iters
        if not complete:
            self.log(f"stopped after {loop.chunks_run} chunks (checkpointed); continue with `exojax {self.command} "
                     f"--resume {self.root}`")
        return loop.state, complete

    def _rows(self, state: Any, hm: dict[str, Any], tick: Any, elapsed_before: float, boards: list[Any],
              mode: str) -> list[dict[str, Any]]:
        """Every member's metrics row of this chunk, with its validation fields when one is due; written out."""
        from exojax.agents import ddpg

        cfg, n = self.cfg, self.n
        val0 = self.members[0].val
        evaluated = val0 is not None and val0.due((tick.done_iters - n) * cfg.agent.num_envs,
                                                  tick.done_iters * cfg.agent.num_envs, final=tick.final)
        out = []
        for i, m in enumerate(self.members):
            mine = {key: v[i] for key, v in hm.items()} if self.stacked else hm
            row = mlib.chunk_row(mine, self.joints, chunk=tick.chunk, iterations=n, num_envs=cfg.agent.num_envs,
                                 updates_per_iteration=cfg.agent.updates_per_iteration, wall_s=tick.wall_s,
                                 elapsed_s=elapsed_before + tick.train_s,
                                 compile_s=self.compile_s if tick.chunks_run == 1 else None)
            if evaluated:  # a host copy of the params: the next chunk donates the state
                params = ddpg.unreplicate(member_tree(state.params, i, self.stacked))
                row.update(m.val.evaluate(params, iteration=tick.done_iters, env_steps=row["env_steps"]))
                self.log((f"member {i}: " if self.stacked else "") + m.val.line(row), echo=mode == "lines")
            m.rows.append(row)
            if self.writer:
                runs.append_csv(m.dir / runs.METRICS, row, self.columns)
            if boards:
                boards[i].write(row)
            if evaluated and self.writer:
                m.val.draw(m.rows, m.dir / VAL_CURVE)
            out.append(row)
        return out

    def _line(self, rows: list[dict[str, Any]], hm: dict[str, Any], tick: Any) -> tuple[str, str]:
        """(progress line, bar postfix) of a chunk."""
        import numpy as np

        if not self.stacked:
            row = rows[0]
            return (mlib.progress_line(row, self.joints, self.total_steps, tick.eta_s),
                    f"{row['env_steps_per_s']:,.0f} steps/s return {row['episode_return']:.1f}")
        ret = np.asarray(hm["episode/return"], np.float64)
        mean = float(np.nanmean(ret)) if np.isfinite(ret).any() else math.nan
        rate = tick.iterations * self.cfg.agent.num_envs * len(self.members) / tick.wall_s
        return (f"chunk {tick.chunk:>4d}  env steps per member {tick.done_iters * self.cfg.agent.num_envs:,d}/"
                f"{self.total_steps:,d}  mean return {mean:9.2f}  {rate:,.0f} env steps/s (all members)  "
                f"ETA {mlib.fmt_duration(tick.eta_s)}", f"{rate:,.0f} steps/s")

    @staticmethod
    def _close(prog: Progress, boards: list[Any]) -> None:
        prog.close()
        for board in boards:
            board.close()

    def finish(self, status: str, chunks_run: int | None = None, train_s: float | None = None,
               cpu_s: float | None = None) -> AttemptResult:
        """Record `status` (running / stopped / interrupted / complete) and this process's timings in run.json
        (`train_cpu_pct`: CPU time over wall time of the training chunks, 200 = two cores busy)."""
        chunks_run = self.chunks_run if chunks_run is None else chunks_run
        train_s = self.train_s if train_s is None else train_s
        cpu_s = self.cpu_s if cpu_s is None else cpu_s
        self.info["status"] = status
        self.info[runs.ATTEMPTS][-1].update({"ended": time.strftime("%Y-%m-%d %H:%M:%S"), "status": status,
                                          "init_compile_s": round(self.init_s, 3),
                                          "chunk_compile_s": round(self.compile_s, 3), "train_s": round(train_s, 3),
                                          "train_cpu_s": round(cpu_s, 3),
                                          "train_cpu_pct": round(cpu_percent(cpu_s, train_s), 1)})
        self._write_run_json()
        return AttemptResult(self.root, status == "complete", self.done_iters * self.cfg.agent.num_envs,
                             self.total_steps, chunks_run, self.compile_s, train_s, self.init_s)
