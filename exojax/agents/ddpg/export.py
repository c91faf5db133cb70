"""Policy export of the DDPG actor: its parameters as the arrays of `exojax.policy_write`'s format.

`policy_contents` reads the actor's layers, LayerNorms and observation statistics out of
`Params`; `exojax.policy_write` builds the manifest and writes the files (actor.npz +
manifest.json), which `exojax.policy.load` reads with numpy only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import jax
import numpy as np

from exojax import policy_write
from exojax.agents.ddpg import networks
from exojax.agents.ddpg import normalizer as norm_lib
from exojax.agents.ddpg.config import Config
from exojax.agents.ddpg.state import Params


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
    enabled = bool(config.normalize_observations)
    stats = host.normalizer
    mean = np.asarray(stats.mean, np.float32) if enabled else np.zeros(obs_size, np.float32)
    std = np.asarray(norm_lib.std(stats), np.float32) if enabled else np.ones(obs_size, np.float32)
    return policy_write.contents(
        [(p[n]["kernel"], p[n]["bias"]) for n in layers], obs_mean=mean, obs_std=std, normalize=enabled,
        obs_clip=config.obs_clip, layer_norms=[(p[n]["scale"], p[n]["bias"]) for n in norms],
        layer_norm_epsilon=networks.LN_EPSILON, action_scale=action_scale, action_names=action_names,
        action_unit=action_unit, extra=manifest_extra)


def export_policy(params: Any, config: Config, folder: str | Path, *, manifest_extra: dict[str, Any] | None = None,
                  action_scale: float | Sequence[float] = 1.0, action_names: Sequence[str] | None = None,
                  action_unit: str = "") -> Path:
    """Write the deterministic actor of `params` (Params or TrainResult) to `folder`; returns it.

    action_scale: physical value of action +1 per action (e.g. 220.0 N m per exo joint).
    """
    manifest, arrays = policy_contents(params, config, manifest_extra=manifest_extra, action_scale=action_scale,
                                       action_names=action_names, action_unit=action_unit)
    return policy_write.write(folder, manifest, arrays)
