"""Host-device count: the default splits the shipped batch sizes; EXOJAX_HOST_DEVICES overrides it."""

from __future__ import annotations

import os

import pytest

from exojax import devices


@pytest.mark.parametrize("cpus, want", [(None, 1), (0, 1), (1, 1), (2, 2), (3, 2), (6, 4), (8, 8), (12, 8),
                                        (24, 8), (128, 8)])
def test_default_count_is_a_power_of_two_that_divides_64(cpus, want):
    n = devices.default_device_count(cpus)
    assert n == want and 64 % n == 0


def test_configure_uses_the_default_or_the_override(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.delenv("EXOJAX_HOST_DEVICES", raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 12)
    devices.configure_host_devices()
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=8"
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setenv("EXOJAX_HOST_DEVICES", "3")
    devices.configure_host_devices()
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=3"
