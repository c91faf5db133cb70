"""Writer of the exported-policy format that `exojax.policy` reads (numpy only, no jax import).

A policy folder holds `actor.npz` (plain float32 arrays, no pickle) and `manifest.json`:
format/version, network (obs_size, action_size, hidden widths, activation "relu", output
"tanh", layer order; `layer_norm` and its epsilon when the hidden layers are Dense ->
LayerNorm -> ReLU, with arrays layer_<i>_ln_scale / _ln_bias), obs_normalization (enabled,
mean, std, clip), action (scale per action, unit, names) and the caller's further top-level
keys (`extra`, e.g. the observation layout). An ensemble folder holds an ensemble manifest
(`ensemble_manifest`) beside its member policy folders.

The agent turns its parameters into the arrays (`exojax.agents.ddpg.export`); this module
owns the files. Nothing time-dependent goes in, so writing the same contents twice gives
identical files, and `same` can tell a stale or foreign export from an up-to-date one.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from exojax.policy import ENSEMBLE_FORMAT, FORMAT, Ensemble

VERSION = 1
RESERVED = ("format", "version", "network", "obs_normalization", "action")
MANIFEST = "manifest.json"
ARRAYS = "actor.npz"

Pair = tuple[np.ndarray, np.ndarray]


def contents(layers: Sequence[Pair], *, obs_mean: np.ndarray, obs_std: np.ndarray, normalize: bool,
             obs_clip: float, layer_norms: Sequence[Pair] = (), layer_norm_epsilon: float = 1e-6,
             action_scale: float | Sequence[float] = 1.0, action_names: Sequence[str] | None = None,
             action_unit: str = "", extra: dict[str, Any] | None = None
             ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(manifest, arrays) of an MLP actor: `layers` (kernel (in, out), bias (out,)) in order, the last the tanh output.

    layer_norms: (scale, bias) of each hidden layer's LayerNorm (empty: a plain MLP, whose
    manifest has no layer-norm keys). obs_mean / obs_std: the observation normalisation
    (`normalize` False: written as given, e.g. zeros and ones). action_scale: physical value
    of action +1 per action (e.g. 220.0 N m per exo joint). extra: further top-level manifest
    keys (none of RESERVED).
    """
    obs_size = int(layers[0][0].shape[0])
    action_size = int(layers[-1][0].shape[1])
    scale = np.broadcast_to(np.asarray(action_scale, np.float64), (action_size,))
    names = list(action_names) if action_names is not None else [f"action_{i}" for i in range(action_size)]
    if len(names) != action_size:
        raise ValueError(f"action_names has {len(names)} names, the actor has {action_size} actions")
    arrays: dict[str, np.ndarray] = {}
    for i, (kernel, bias) in enumerate(layers):
        arrays[f"layer_{i}_kernel"] = np.asarray(kernel, np.float32)
        arrays[f"layer_{i}_bias"] = np.asarray(bias, np.float32)
    for i, (ln_scale, ln_bias) in enumerate(layer_norms):
        arrays[f"layer_{i}_ln_scale"] = np.asarray(ln_scale, np.float32)
        arrays[f"layer_{i}_ln_bias"] = np.asarray(ln_bias, np.float32)
    network = {"obs_size": obs_size, "action_size": action_size,
               "hidden": [int(kernel.shape[1]) for kernel, _ in layers[:-1]],
               "activation": "relu", "output_activation": "tanh", "n_layers": len(layers),
               "arrays": "layer_<i>_kernel (in, out), layer_<i>_bias (out,); y = x @ kernel + bias"}
    if layer_norms:  # only when on: a plain MLP's manifest is unchanged
        network |= {"layer_norm": True, "layer_norm_epsilon": layer_norm_epsilon,
                    "layer_norm_formula": "hidden layer i: relu(ln_scale * (y - mean(y)) / sqrt(var(y) + epsilon) "
                                          "+ ln_bias), mean and var over the layer's units; arrays "
                                          "layer_<i>_ln_scale, layer_<i>_ln_bias (out,)"}
    mean, std = np.asarray(obs_mean, np.float32), np.asarray(obs_std, np.float32)
    arrays["obs_mean"], arrays["obs_std"] = mean, std
    manifest: dict[str, Any] = {
        "format": FORMAT, "version": VERSION,
        "network": network,
        "obs_normalization": {"enabled": bool(normalize), "mean": mean.tolist(), "std": std.tolist(),
                              "clip": float(obs_clip), "formula": "clip((obs - mean) / std, -clip, clip)"},
        "action": {"range": [-1.0, 1.0], "scale": scale.tolist(), "unit": action_unit, "names": names},
    }
    for k, v in (extra or {}).items():
        if k in RESERVED:
            raise ValueError(f"manifest_extra key {k!r} collides with a manifest field ({', '.join(RESERVED)})")
        manifest[k] = v
    return manifest, arrays


def write_manifest(folder: str | Path, manifest: dict[str, Any]) -> Path:
    """Write `folder`/manifest.json (replaced atomically; NaN refused); returns its path."""
    path = Path(folder) / MANIFEST
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, allow_nan=False) + "\n")
    tmp.replace(path)
    return path


def write(folder: str | Path, manifest: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """Write a policy folder (actor.npz + manifest.json, made if missing); returns it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / ARRAYS, **arrays)
    write_manifest(folder, manifest)
    return folder


def same(a: str | Path, b: str | Path) -> bool:
    """True when two policy folders hold the same manifest and bitwise the same arrays."""
    a, b = Path(a), Path(b)
    try:
        if json.loads((a / MANIFEST).read_text()) != json.loads((b / MANIFEST).read_text()):
            return False
        with np.load(a / ARRAYS, allow_pickle=False) as x, np.load(b / ARRAYS, allow_pickle=False) as y:
            if sorted(x.files) != sorted(y.files):
                return False
            return all(x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]) for k in x.files)
    except (OSError, ValueError):
        return False


def write_safely(folder: str | Path, manifest: dict[str, Any], arrays: dict[str, np.ndarray], *,
                 force: bool = False) -> tuple[Path, str]:
    """Write a policy folder without silently replacing a different one there.

    Returns (folder, what): "written" (new), "unchanged" (the same policy already there) or
    "replaced" (differed, force=True). A differing policy without force raises FileExistsError.
    """
    folder = Path(folder)
    if not folder.exists() or (folder.is_dir() and not any(folder.iterdir())):
        write(folder, manifest, arrays)
        return folder, "written"
    if not folder.is_dir():
        raise FileExistsError(f"{folder} exists and is not a folder")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".policy-", dir=folder.parent))
    try:
        write(tmp, manifest, arrays)
        if same(tmp, folder):
            return folder, "unchanged"
        if not force:
            raise FileExistsError(f"{folder} already holds a different policy export (other checkpoint, config or "
                                  "files); refusing to overwrite it: pass --force to replace it, or --out "
                                  "another folder")
        old = folder.with_name(folder.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        folder.replace(old)
        tmp.replace(folder)
        shutil.rmtree(old, ignore_errors=True)
        return folder, "replaced"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def ensemble_manifest(names: Sequence[str], ensemble: Ensemble, sources: list[dict[str, Any]]) -> dict[str, Any]:
    """The manifest of an ensemble folder whose member folders `names` hold `ensemble`'s members, in order.

    sources: where each member came from (free-form entries, one per member). When a member
    reads a subset of the ensemble's observation, `observation_member` names the widest member
    and `member_observations` gives each member's entries (None: the whole observation).
    """
    names = list(names)
    if len(names) != len(ensemble.members):
        raise ValueError(f"{len(names)} member folder names for {len(ensemble.members)} members")
    manifest = {
        "format": ENSEMBLE_FORMAT, "version": VERSION, "combine": "mean of the members' actions",
        "members": names,
        "sources": sources,
        "observation_layout": ensemble.observation_layout,
        "action": ensemble.members[0].manifest["action"],
    }
    if any(idx is not None for idx in ensemble.obs_index):
        manifest["observation_member"] = names[ensemble.widest]
        manifest["member_observations"] = {n: None if idx is None else idx.tolist()
                                           for n, idx in zip(names, ensemble.obs_index)}
    return manifest
