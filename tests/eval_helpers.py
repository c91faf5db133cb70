"""Shared helpers of the eval / native tests: a small protocol and a PD-like exported policy."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from exojax.policy import FORMAT

SMALL_SCALES = (0.5, 1.2)
PD_POLICY_KP, PD_POLICY_KD = 2400.0, 10.0


def write_pd_policy(folder: Path, layout: list[dict], torque_limit: float = 220.0, kp: float = PD_POLICY_KP,
                    kd: float = PD_POLICY_KD) -> Path:
    """An exported policy (manifest + actor.npz) whose relu-tanh MLP computes a saturating PD:
    action = tanh((kp * error - kd * velocity) / limit), through obs normalisation."""
    names = [e["name"] for e in layout]
    n_obs = len(names)
    rng = np.random.default_rng(0)
    mean = rng.normal(0.0, 0.1, n_obs)
    std = rng.uniform(0.5, 2.0, n_obs)
    # u_j = (kp e_j - kd v_j) / limit on raw obs; with x = (obs - mean) / std:
    w = np.zeros((n_obs, 3))
    for j, joint in enumerate(("hip_r", "knee_r", "ankle_r")):
        w[names.index(f"{joint}.error"), j] = kp / torque_limit
        w[names.index(f"{joint}.velocity"), j] = -kd / torque_limit
    w_norm = w * std[:, None]  # acts on x
    b_norm = mean @ w
    k0 = np.concatenate([w_norm, -w_norm], axis=1)  # relu(u), relu(-u)
    b0 = np.concatenate([b_norm, -b_norm])
    k1, b1 = np.eye(6), np.zeros(6)
    k2 = np.concatenate([np.eye(3), -np.eye(3)], axis=0)
    b2 = np.zeros(3)
    arrays = {"layer_0_kernel": k0, "layer_0_bias": b0, "layer_1_kernel": k1, "layer_1_bias": b1,
              "layer_2_kernel": k2, "layer_2_bias": b2, "obs_mean": mean, "obs_std": std}
    arrays = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
    manifest = {
        "format": FORMAT, "version": 1,
        "network": {"obs_size": n_obs, "action_size": 3, "hidden": [6, 6], "activation": "relu",
                    "output_activation": "tanh", "n_layers": 3},
        "obs_normalization": {"enabled": True, "mean": arrays["obs_mean"].tolist(),
                              "std": arrays["obs_std"].tolist(), "clip": 1e6},
        "action": {"range": [-1.0, 1.0], "scale": [torque_limit] * 3, "unit": "N m",
                   "names": ["exo_hip_r", "exo_knee_r", "exo_ankle_r"]},
        "observation_layout": layout,
    }
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "actor.npz", **arrays)
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


def checkpoint_arrays(run_dir: Path) -> list[np.ndarray]:
    """Every array of the newest checkpoint of a run folder's whole train state (host numpy)."""
    import jax

    from exojax.agents import ddpg
    from exojax.experiment import make_env
    from exojax.pipeline import runs
    from exojax.pipeline.policy_io import restore_template

    cfg = runs.read_config(run_dir)
    env = make_env(cfg.env)
    template = restore_template(cfg, env, run_dir / runs.CHECKPOINTS)
    state, _ = ddpg.restore(run_dir / runs.CHECKPOINTS, template)
    return [np.asarray(x) for x in jax.tree.leaves(state) if isinstance(x, jax.Array)]
