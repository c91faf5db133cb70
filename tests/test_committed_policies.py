"""Every policy committed under docs/results loads with the numpy loader and drives its own config's env.

A policy folder is any `policy/` with a `manifest.json` (single policies and ensembles, also
the nested members of sweeps, e.g. docs/results/driver/ddpg/members/0/policy); its config is
the `config.toml` beside it. Each runs a few control steps of native MuJoCo (no MJX compile)
on the first pattern of its training set: finite actions in [-1, 1], a finite trajectory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exojax import policy as np_policy
from exojax.experiment import load_experiment
from exojax.sim.model import build_model
from exojax.sim.native import NativeExoGaitEnv

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"
POLICIES = sorted(p.parent for p in RESULTS.rglob("policy/manifest.json"))
STEPS = 15
_MODELS: dict = {}  # one compiled MjModel per model config, shared by the policies


def test_the_results_hold_policies_including_nested_ones():
    rel = [str(p.relative_to(RESULTS)) for p in POLICIES]
    assert "default/policy" in rel and "driver/ddpg/members/0/policy" in rel
    assert len(POLICIES) >= 20


@pytest.mark.parametrize("folder", POLICIES, ids=lambda p: str(p.relative_to(RESULTS).parent))
def test_committed_policy_runs_against_its_own_env(folder: Path):
    config = folder.parent / "config.toml"
    assert config.is_file(), f"{folder}: no config.toml beside the policy"
    env_cfg = load_experiment(config).env
    pol = np_policy.load(folder)
    key = repr(env_cfg.model)
    if key not in _MODELS:
        _MODELS[key] = build_model(env_cfg.model)
    env = NativeExoGaitEnv(env_cfg, model=_MODELS[key])  # the config's own pattern sets
    assert pol.observation_layout == env.observation_layout
    assert (pol.obs_size, pol.action_size) == (env.observation_size, env.action_size)
    u = env_cfg.user
    spec = {"desired_index": 0, "desired_scale": 1.0, "baseline_index": 0, "baseline_scale": 1.0,
            "kp": float(np.mean(u.kp_range)), "kd": float(np.mean(u.kd_range)),
            "user_torque_limit": float(np.mean(u.torque_limit_range))}
    obs = env.reset_to(spec)
    for _ in range(STEPS):
        action = pol(obs)
        assert action.shape == (env.action_size,)
        assert np.isfinite(action).all() and np.abs(action).max() <= 1.0
        obs, reward, done, _ = env.step(action)
        assert np.isfinite(obs).all() and np.isfinite(reward) and not env.failed
        assert not done
