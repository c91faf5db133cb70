"""Host-device setup: one XLA CPU device uses about one core, so we split the CPU into several.

Must run before jax is imported; the CLI and the test suite call it first thing.
"""

from __future__ import annotations

import os

_FLAG = "--xla_force_host_platform_device_count"
# More devices than this buys little (8 envs per device at num_envs = 64) and must still divide the batch.
MAX_DEFAULT_DEVICES = 8


def default_device_count(cpus: int | None, cap: int = MAX_DEFAULT_DEVICES) -> int:
    """The largest power of two <= `cpus`, at most `cap`: it divides the shipped configs' num_envs = 64.

    One device per core would be 12 or 24 on common machines, which no power-of-two batch splits over.
    """
    n = max(1, min(cpus or 1, cap))
    return 1 << (n.bit_length() - 1)


def configure_host_devices(count: int | None = None) -> None:
    """Ask XLA for `count` CPU devices (default: `default_device_count` of the cores, env EXOJAX_HOST_DEVICES).

    A flag the user already set in XLA_FLAGS wins. Has no effect once jax is initialised.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags:
        return
    if count is None:
        raw = os.environ.get("EXOJAX_HOST_DEVICES", str(default_device_count(os.cpu_count())))
        try:
            count = int(raw)
        except ValueError:
            raise SystemExit(f"EXOJAX_HOST_DEVICES must be an integer number of devices, got {raw!r}") from None
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={max(1, count)}".strip()


def quiet_mjx_import() -> None:
    """Import mujoco.mjx once with stdout muted: without the optional `warp` package it prints
    two 'Failed to import warp' lines on import, which are noise for a CPU/JAX user."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        import mujoco.mjx  # noqa: F401
