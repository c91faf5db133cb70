"""Training, export and the numpy loader on the impedance drive (experiments/tiny.toml, light model)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from exojax import cli
from exojax import policy as np_policy

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
# Soft gains: tiny runs 5 ms physics steps, where the 1 ms driver gains would not be stable.
IMPEDANCE = ["--set", "env.drive=impedance", "--set", "env.driver.action=offset+torque",
             "--set", "env.driver.kp=[2000, 2000, 1000]", "--set", "env.driver.kd=[20, 20, 10]",
             "--set", "env.driver.offset_range_deg=[0.5, 0.5, 0.2]", "--set", "env.driver.action_expo=[0.5, 0.5, 0.9]"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("driver_pipeline")
    a, b = root / "a", root / "b"
    for out in (a, b):
        assert cli.main(["train", "--config", str(TINY), *IMPEDANCE, "--out", str(out), "--progress", "none"]) == 0
    return a, b


def test_same_seed_is_bitwise_identical_on_the_driver(runs):
    a, b = runs
    pa, pb = np.load(a / "policy" / "actor.npz"), np.load(b / "policy" / "actor.npz")
    assert sorted(pa.files) == sorted(pb.files)
    for k in pa.files:
        np.testing.assert_array_equal(pa[k], pb[k])
    assert (a / "metrics.csv").read_text().splitlines()[1].split(",")[:9] == \
        (b / "metrics.csv").read_text().splitlines()[1].split(",")[:9]


def test_manifest_describes_the_driver_and_the_loader_reproduces_jax(runs):
    import jax
    import jax.numpy as jnp

    from exojax.eval import controllers as C

    a, _ = runs
    manifest = json.loads((a / "policy" / "manifest.json").read_text())
    drive = manifest["drive"]
    assert drive["kind"] == "impedance" and drive["kp"] == [2000.0, 2000.0, 1000.0] and drive["physics_dt_s"] == 0.005
    names = manifest["action"]["names"]
    assert names[:3] == ["exo_hip_r.offset", "exo_knee_r.offset", "exo_ankle_r.offset"]
    assert names[3:] == ["exo_hip_r.torque", "exo_knee_r.torque", "exo_ankle_r.torque"]
    np.testing.assert_allclose(manifest["action"]["scale"], list(np.deg2rad([0.5, 0.5, 0.2])) + [50.0] * 3)
    assert drive["action_expo"] == [0.5, 0.5, 0.9] * 2  # per action: the offsets, then the torques
    pol = np_policy.load(a / "policy")
    assert pol.action_size == 6
    obs = np.random.default_rng(0).normal(0.0, 1.0, (16, pol.obs_size))
    params, _ = C.policy_params(a / "policy")
    a_jx = np.asarray(jax.vmap(lambda o: C.actor_forward(params, o))(jnp.asarray(obs, jnp.float32)))
    np.testing.assert_allclose(pol(obs), a_jx, atol=2e-5)
    act = pol(obs)
    e = np.array([0.5, 0.5, 0.9] * 2)
    np.testing.assert_allclose(pol.torque(obs), ((1 - e) * act + e * act**3) * np.asarray(manifest["action"]["scale"]),
                               rtol=1e-12)
