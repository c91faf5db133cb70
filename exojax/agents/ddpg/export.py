"""Policy export: a folder with `actor.npz` (plain arrays, no pickle) and `manifest.json`.

manifest.json: format/version, network (obs_size, action_size, hidden widths, activation
"relu", output "tanh", layer order; `layer_norm` and its epsilon when the hidden layers are
Dense -> LayerNorm -> ReLU, with arrays layer_<i>_ln_scale / _ln_bias), obs_normalization
(enabled, mean, std, clip), action (scale per action, unit, names) and whatever the env
passes in `manifest_extra` (e.g. the observation layout) as further top-level keys.
`exojax.policy.load` reads it with numpy only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import jax
import numpy as np

from exojax.agents.ddpg import networks
from exojax.agents.ddpg import normalizer as norm_lib
from exojax.agents.ddpg.config import Config
from exojax.agents.ddpg.state import Params

FORMAT = "exojax-policy"
VERSION = 1
_RESERVED = ("format", "version", "network", "obs_normalization", "action")


def policy_contents(params: Any, config: Config, *, manifest_extra: dict[str, Any] | None = None,
                    action_scale: float | Sequence[float] = 1.0, action_names: Sequence[str] | None = None,
                    action_unit: str = "") -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(manifest, arrays) of the deterministic actor of `params` (Params or TrainResult): what
    `export_policy` writes, in memory (`exojax.policy.Policy(manifest, arrays)` runs it)."""
    params = getattr(params, "params", params)
    if not isinstance(params, Params):
        raise TypeError(f"export_policy needs Params or a TrainResult, got {type(params).__name__}")
    host = jax.tree.map(np.asarray, jax.device_get(params))
    layers = networks.actor_layers(config.actor_hidden)
    norms = networks.norm_layers(config.actor_hidden, config.layer_norm)
    p = host.actor["params"]
    if set(p) != set(layers) | set(norms):
        raise ValueError(f"actor params have layers {sorted(p)}, config.actor_hidden and layer_norm imply "
                         f"{layers + norms}")
    if p[layers[0]]["kernel"].ndim != 2:
        raise ValueError("export_policy needs one member's unreplicated params (kernel with 2 dims); "
                         "use TrainResult.params or SweepResult.member_params(i)")
    obs_size = int(p[layers[0]]["kernel"].shape[0])
    action_size = int(p["out"]["kernel"].shape[1])
    scale = np.broadcast_to(np.asarray(action_scale, np.float64), (action_size,))
    names = list(action_names) if action_names is not None else [f"action_{i}" for i in range(action_size)]
    if len(names) != action_size:
        raise ValueError(f"action_names has {len(names)} names, the actor has {action_size} actions")
    enabled = bool(config.normalize_observations)
    stats = host.normalizer
    mean = np.asarray(stats.mean, np.float32) if enabled else np.zeros(obs_size, np.float32)
    std = np.asarray(norm_lib.std(stats), np.float32) if enabled else np.ones(obs_size, np.float32)
    arrays = {}
    for i, name in enumerate(layers):
        arrays[f"layer_{i}_kernel"] = np.asarray(p[name]["kernel"], np.float32)
        arrays[f"layer_{i}_bias"] = np.asarray(p[name]["bias"], np.float32)
    for i, name in enumerate(norms):
        arrays[f"layer_{i}_ln_scale"] = np.asarray(p[name]["scale"], np.float32)
        arrays[f"layer_{i}_ln_bias"] = np.asarray(p[name]["bias"], np.float32)
    network = {"obs_size": obs_size, "action_size": action_size, "hidden": [int(w) for w in config.actor_hidden],
               "activation": "relu", "output_activation": "tanh", "n_layers": len(layers),
               "arrays": "layer_<i>_kernel (in, out), layer_<i>_bias (out,); y = x @ kernel + bias"}
    if norms:  # only when on: a plain MLP's manifest is unchanged
        network |= {"layer_norm": True, "layer_norm_epsilon": networks.LN_EPSILON,
                    "layer_norm_formula": "hidden layer i: relu(ln_scale * (y - mean(y)) / sqrt(var(y) + epsilon) "
                                          "+ ln_bias), mean and var over the layer's units; arrays "
                                          "layer_<i>_ln_scale, layer_<i>_ln_bias (out,)"}
    arrays["obs_mean"], arrays["obs_std"] = mean, std
    manifest: dict[str, Any] = {
        "format": FORMAT, "version": VERSION,
        "network": network,
        "obs_normalization": {"enabled": enabled, "mean": mean.tolist(), "std": std.tolist(),
                              "clip": float(config.obs_clip), "formula": "clip((obs - mean) / std, -clip, clip)"},
        "action": {"range": [-1.0, 1.0], "scale": scale.tolist(), "unit": action_unit, "names": names},
    }
    for k, v in (manifest_extra or {}).items():
        if k in _RESERVED:
            raise ValueError(f"manifest_extra key {k!r} collides with a manifest field ({', '.join(_RESERVED)})")
        manifest[k] = v
    return manifest, arrays


def export_policy(params: Any, config: Config, folder: str | Path, *, manifest_extra: dict[str, Any] | None = None,
                  action_scale: float | Sequence[float] = 1.0, action_names: Sequence[str] | None = None,
                  action_unit: str = "") -> Path:
    """Write the deterministic actor of `params` (Params or TrainResult) to `folder`; returns it.

    action_scale: physical value of action +1 per action (e.g. 220.0 N m per exo joint).
    """
    manifest, arrays = policy_contents(params, config, manifest_extra=manifest_extra, action_scale=action_scale,
                                       action_names=action_names, action_unit=action_unit)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "actor.npz", **arrays)
    text = json.dumps(manifest, indent=2, allow_nan=False)
    tmp = folder / "manifest.json.tmp"
    tmp.write_text(text + "\n")
    tmp.replace(folder / "manifest.json")
    return folder
