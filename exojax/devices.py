"""Host-device setup: one XLA CPU device uses about one core, so we split the CPU into several.

Must run before jax is imported; the CLI and the test suite call it first thing.
"""

from __future__ import annotations

import os

_FLAG = "--xla_force_host_platform_device_count"


def configure_host_devices(count: int | None = None) -> None:
    """Ask XLA for `count` CPU devices (default: the number of cores, env EXOJAX_HOST_DEVICES).

    A flag the user already set in XLA_FLAGS wins. Has no effect once jax is initialised.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags:
        return
    if count is None:
        raw = os.environ.get("EXOJAX_HOST_DEVICES", str(os.cpu_count() or 1))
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
