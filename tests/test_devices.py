"""Host-device count: the default splits the shipped batch sizes; a command may prefer its own count;
EXOJAX_HOST_DEVICES overrides both."""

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


def test_a_commands_preferred_count_applies_unless_the_user_sets_one(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.delenv("EXOJAX_HOST_DEVICES", raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    devices.configure_host_devices(preferred=1)
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=1"
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setenv("EXOJAX_HOST_DEVICES", "2")
    devices.configure_host_devices(preferred=1)
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2"
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=4")  # the user's own flag wins
    devices.configure_host_devices(preferred=1)
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=4"


def test_train_uses_one_device_for_a_new_run_and_a_run_folders_own_count_to_continue(tmp_path):
    import argparse
    import json

    from exojax.pipeline import train

    def args(**kw):
        return argparse.Namespace(**{"resume": None, "out": None, **kw})

    assert train.host_devices(args()) == train.TRAIN_DEVICES == 1
    assert train.host_devices(args(out=tmp_path / "new")) == 1
    (tmp_path / "run.json").write_text(json.dumps({"devices": 2, "status": "stopped"}))
    assert train.host_devices(args(resume=tmp_path)) == 2
    assert train.host_devices(args(out=tmp_path)) == 2  # --out of the same run continues it
    (tmp_path / "run.json").write_text(json.dumps({"status": "running"}))  # an older run.json without the count
    assert train.host_devices(args(resume=tmp_path)) == 1
