"""Policy export: actor.npz + manifest.json; the numpy loader matches the JAX actor; reader and writer import no jax."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exojax import policy as policy_lib
from exojax.agents import ddpg
from exojax.agents.probes import ProbeEnv

CFG = ddpg.Config.paper(actor_hidden=(32, 24, 16), critic_hidden=(16, 16, 16), num_envs=4, updates_per_iteration=1,
                        batch_size=16, buffer_size=64, warmup_steps=0, normalize_observations=True)


@pytest.fixture(scope="module")
def trained():
    return ddpg.train(ProbeEnv("action_reward"), CFG, seed=0, num_env_steps=120, iterations_per_chunk=30)


def test_export_round_trip_matches_jax(trained, tmp_path: Path):
    layout = {"obs": ["x", "y"]}
    folder = ddpg.export_policy(trained, CFG, tmp_path / "pol", manifest_extra={"observation_layout": layout},
                                action_scale=220.0, action_names=["exo_knee_r"], action_unit="N m")
    man = json.loads((folder / "manifest.json").read_text())
    assert man["observation_layout"] == layout and man["network"]["hidden"] == [32, 24, 16]
    assert man["obs_normalization"]["enabled"] and man["action"]["scale"] == [220.0]
    assert np.std(man["obs_normalization"]["mean"]) > 0  # real running stats, not defaults
    with np.load(folder / "actor.npz", allow_pickle=False) as data:
        assert all(data[k].dtype == np.float32 for k in data.files)
    pol = policy_lib.load(folder)
    obs = np.random.default_rng(0).uniform(-3, 3, (64, 2)).astype(np.float32)  # some beyond the clip
    jax_act = np.asarray(ddpg.make_policy(trained)(obs))
    np.testing.assert_allclose(pol(obs), jax_act, atol=1e-5)
    np.testing.assert_allclose(pol(obs[3]), jax_act[3], atol=1e-5)
    np.testing.assert_allclose(pol.torque(obs), 220.0 * jax_act, atol=220 * 1e-5)
    assert pol.action_names == ["exo_knee_r"]


def test_export_errors(trained, tmp_path: Path):
    with pytest.raises(ValueError, match="collides"):
        ddpg.export_policy(trained, CFG, tmp_path / "x", manifest_extra={"network": 1})
    with pytest.raises(ValueError, match="action_names"):
        ddpg.export_policy(trained, CFG, tmp_path / "x", action_names=["a", "b"])
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        policy_lib.load(tmp_path / "nothing")
    ddpg.export_policy(trained, CFG, tmp_path / "p")
    with pytest.raises(ValueError, match="expects 2"):
        policy_lib.load(tmp_path / "p")(np.zeros(3))


def test_policy_module_does_not_import_jax(trained, tmp_path: Path):
    ddpg.export_policy(trained, CFG, tmp_path / "p")
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "jax" or name.startswith(("jax.", "jaxlib", "flax", "optax")):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import importlib.util, numpy as np
spec = importlib.util.spec_from_file_location("exojax_policy", {str(Path(policy_lib.__file__))!r})
mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
p = mod.load({str(tmp_path / "p")!r})
from exojax import policy_write  # the format's writer is numpy-only too
layers = [(np.eye(2), np.zeros(2)), (np.ones((2, 1)), np.zeros(1))]
m, a = policy_write.contents(layers, obs_mean=np.zeros(2), obs_std=np.ones(2), normalize=False, obs_clip=5.0)
q = mod.load(policy_write.write({str(tmp_path / "w")!r}, m, a))
print(p(np.zeros(2)).shape, round(float(q(np.ones(2))[0]), 6), "jax" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["(1,)", str(round(float(np.tanh(2.0)), 6)), "False"]
