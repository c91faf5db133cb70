"""Test setup: two XLA host devices (as the CLI uses), before anything imports jax."""

import os

from exojax.devices import configure_host_devices

configure_host_devices(2)
os.environ.setdefault("MPLBACKEND", "Agg")
