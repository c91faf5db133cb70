"""The training commands' process setup (`exojax train`, `exojax sweep`): processes, devices, compile cache,
SIGTERM.

No jax import at module level.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

from exojax.config import ConfigError
from exojax.experiment import ExperimentConfig


def add_process_arguments(parser: argparse.ArgumentParser) -> None:
    """--coordinator HOST:PORT --num-processes N --process-id I: one run over several processes (machines)."""
    group = parser.add_argument_group("several processes (jax.distributed: run the same command once per process, "
                                      "each with its own --process-id, all with the same --out on a shared disk)")
    group.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                       help="address of process 0, which coordinates the run (e.g. 10.0.0.1:12355)")
    group.add_argument("--num-processes", type=int, default=None, metavar="N", help="processes in the run")
    group.add_argument("--process-id", type=int, default=None, metavar="I", help="this process, 0..N-1")


def join_processes(args: argparse.Namespace) -> None:
    """Join the multi-process run the arguments name (before any jax computation); nothing without them."""
    given = [args.coordinator is not None, args.num_processes is not None, args.process_id is not None]
    if not any(given):
        return
    if not all(given):
        raise ConfigError("--coordinator, --num-processes and --process-id go together (the arguments of "
                          "jax.distributed.initialize): give all three, or none for one process")
    if getattr(args, "out", None) is None and getattr(args, "resume", None) is None:
        raise ConfigError("a multi-process run needs --out DIR (or --resume DIR): every process must name the "
                          "same folder")
    from exojax.parallel import join

    try:
        join(args.coordinator, args.num_processes, args.process_id)
    except ValueError as err:
        raise ConfigError(str(err)) from None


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


def _interrupt(signum: int, frame: FrameType | None) -> None:
    """Signal handler: raise KeyboardInterrupt, as Ctrl-C does."""
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises KeyboardInterrupt; the previous handler is restored after.

    A batch scheduler stops a job with SIGTERM, whose default action ends the process at once:
    no log line, run.json left "running". As a KeyboardInterrupt it takes the Ctrl-C path,
    which logs where to resume and records the run as interrupted.
    """
    if threading.current_thread() is not threading.main_thread():  # signal handlers are main-thread only
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
