"""Test setup: two XLA host devices (as the CLI uses), before anything imports jax."""

import os

from exojax.devices import configure_host_devices, quiet_mjx_import

configure_host_devices(2)
quiet_mjx_import()
os.environ.setdefault("MPLBACKEND", "Agg")

# Identical programs compiled by different tests (the env's vmapped step, say) hit this
# cache instead of compiling again; it lives beside pytest's own cache, one folder per
# pytest-xdist worker (JAX writes its entries in place, so two processes must not share one).
import jax  # noqa: E402

_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "main")
jax.config.update("jax_compilation_cache_dir",
                  os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "jax", _WORKER))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)

import gc  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def release_compiled_programs():
    """Free the compiled programs of each test module once it is done.

    XLA's CPU backend maps every executable's code and data into memory regions of their own;
    the whole suite in one process compiles thousands of programs and, with JAX's caches
    holding all of them, passed the kernel's limit on memory mappings (vm.max_map_count,
    65530 by default), after which LLVM crashed (SIGSEGV) while compiling or loading one more.
    """
    yield
    jax.clear_caches()
    gc.collect()
