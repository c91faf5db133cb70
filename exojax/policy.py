"""Numpy-only loader of exported policies (no jax import): `load(folder) -> Policy`.

`policy(obs)` -> action in [-1, 1] (obs of shape (obs_size,) or (batch, obs_size)); hidden
layers are relu(x @ kernel + bias), or with the manifest's `network.layer_norm`
relu(LayerNorm(x @ kernel + bias)) (learned scale and bias, the manifest's epsilon);
`policy.torque(obs)` -> action * action scale (e.g. N m per exo joint). The manifest's
other fields (observation layout, ...) are in `policy.manifest`.

A residual policy (manifest `prior`, type `pd`) returns the total command
clip(pd + residual_scale * actor, -1, 1), with pd = clip((kp * obs[error_index] - kd *
obs[velocity_index]) / torque_limit_nm, -1, 1) and residual_scale one number or one per
action: `apply_prior` is that law.

An ensemble folder (manifest format `exojax-policy-ensemble`, written by `exojax ensemble`)
holds member policy folders `member_<i>/` of the format above; `load` returns an `Ensemble`
with the same interface, whose action is the mean of its members' actions (each member's
total command, prior included). Members trained from different seeds fail in different
places out of their training distribution, so their mean is steadier than any one of them.
Members may observe different subsets of one observation (e.g. with and without the gait
phase): the ensemble's observation is the widest member's layout, and each member reads its
own entries from it by name (`observation_index`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from exojax.config import ConfigError

FORMAT = "exojax-policy"
ENSEMBLE_FORMAT = "exojax-policy-ensemble"
PRIOR_KEYS = ("kp", "kd", "error_index", "velocity_index", "torque_limit_nm", "residual_scale")


def prior_arrays(prior: dict[str, Any], xp: Any = np, float_dtype: Any = np.float64) -> dict[str, Any]:
    """A manifest prior's numeric entries as `xp` arrays: the indices as integers, the rest `float_dtype`."""
    return {k: xp.asarray(prior[k], xp.int32 if k.endswith("index") else float_dtype) for k in PRIOR_KEYS}


def apply_prior(prior: dict[str, Any], obs: Any, residual: Any, xp: Any = np) -> Any:
    """Total command of a residual policy: clip(pd(obs) + scale * residual, -1, 1) (xp: numpy or jax.numpy)."""
    err = xp.take(obs, xp.asarray(prior["error_index"]), axis=-1)
    vel = xp.take(obs, xp.asarray(prior["velocity_index"]), axis=-1)
    pd = xp.clip((prior["kp"] * err - prior["kd"] * vel) / prior["torque_limit_nm"], -1.0, 1.0)
    return xp.clip(pd + prior["residual_scale"] * residual, -1.0, 1.0)


class Policy:
    """A deterministic MLP actor: relu hidden layers (optionally layer-normed), tanh output, optional obs
    normalisation."""

    def __init__(self, manifest: dict[str, Any], arrays: dict[str, np.ndarray], folder: Path | None = None) -> None:
        self.manifest = manifest
        self.folder = folder
        net = manifest["network"]
        self.obs_size = int(net["obs_size"])
        self.action_size = int(net["action_size"])
        self.layers = [(np.asarray(arrays[f"layer_{i}_kernel"], np.float64), np.asarray(arrays[f"layer_{i}_bias"],
                        np.float64)) for i in range(int(net["n_layers"]))]
        # LayerNorm (scale, bias) per hidden layer; empty for a plain MLP
        self.layer_norm = bool(net.get("layer_norm", False))
        self.ln_epsilon = float(net.get("layer_norm_epsilon", 1e-6))
        self.norms = [(np.asarray(arrays[f"layer_{i}_ln_scale"], np.float64),
                       np.asarray(arrays[f"layer_{i}_ln_bias"], np.float64))
                      for i in range(len(self.layers) - 1)] if self.layer_norm else []
        norm = manifest["obs_normalization"]
        self.normalize = bool(norm["enabled"])
        self.obs_mean = np.asarray(arrays["obs_mean"], np.float64)
        self.obs_std = np.asarray(arrays["obs_std"], np.float64)
        self.obs_clip = float(norm["clip"])
        self.action_scale = np.asarray(manifest["action"]["scale"], np.float64)
        self.action_names = list(manifest["action"]["names"])
        self.action_unit = manifest["action"].get("unit", "")
        # The impedance driver's action curve (absent: linear; see action_curve).
        self.action_expo = _expo(manifest.get("drive", {}).get("action_expo", 0.0), self.action_size)
        self.observation_layout = manifest.get("observation_layout")  # None in manifests without one
        self.prior = manifest.get("prior")  # None, or the manifest's PD prior (a residual policy)
        if self.prior is not None:
            if self.prior.get("type") != "pd" or any(k not in self.prior for k in PRIOR_KEYS):
                raise ValueError(f"manifest prior {self.prior}: expected type 'pd' with keys {PRIOR_KEYS}")
            self._prior = prior_arrays(self.prior)

    def __call__(self, obs: Any) -> np.ndarray:
        """Action(s) in [-1, 1] for one observation or a batch."""
        x = np.asarray(obs, np.float64)
        if x.shape[-1] != self.obs_size:
            raise ValueError(f"observation has {x.shape[-1]} entries, the policy expects {self.obs_size}")
        if self.normalize:
            x = np.clip((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        for i, (kernel, bias) in enumerate(self.layers[:-1]):
            x = x @ kernel + bias
            if self.layer_norm:
                x = layer_norm(x, *self.norms[i], self.ln_epsilon)
            x = np.maximum(x, 0.0)
        kernel, bias = self.layers[-1]
        action = np.tanh(x @ kernel + bias)
        if self.prior is not None:
            action = apply_prior(self._prior, np.asarray(obs, np.float64), action)
        return action

    def torque(self, obs: Any) -> np.ndarray:
        """Physical command: action * action scale (N m for the exo policy; through the driver's
        action curve for an impedance policy)."""
        return action_curve(self(obs), self.action_expo) * self.action_scale


def layer_norm(x: Any, scale: Any, bias: Any, epsilon: float, xp: Any = np) -> Any:
    """LayerNorm over the last axis (flax.linen.LayerNorm's): scale (x - mean) / sqrt(var + eps) + bias."""
    mean = xp.mean(x, axis=-1, keepdims=True)
    var = xp.mean(xp.square(x - mean), axis=-1, keepdims=True)
    return scale * (x - mean) / xp.sqrt(var + epsilon) + bias


def action_curve(a: Any, e: float | np.ndarray) -> Any:
    """The impedance driver's action curve (1 - e) a + e a^3 on [-1, 1] (`env.driver.action_expo`:
    one e, or one per action; numpy or jnp arrays alike)."""
    if np.ndim(e) == 0 and e == 0.0:
        return a
    return (1.0 - e) * a + e * a**3


def _expo(value: Any, action_size: int) -> float | np.ndarray:
    """A manifest's drive.action_expo: one number, or one per action (a list of action_size)."""
    if isinstance(value, list):
        if len(value) != action_size:
            raise ValueError(f"manifest drive.action_expo has {len(value)} entries, the policy {action_size} actions")
        return np.asarray(value, np.float64)
    return float(value)


def _layout_names(pol: Policy) -> list[str] | None:
    return None if pol.observation_layout is None else [e["name"] for e in pol.observation_layout]


def observation_index(members: list[Policy]) -> tuple[int, list[np.ndarray | None]]:
    """The widest member (whose layout holds every member's entries) and each member's entries in it.

    Returns (index of the widest member, per member the positions of its observation entries
    in the widest layout, or None where the member reads the whole observation). Raises
    ValueError naming the member when the layouts do not nest (a member observes an entry
    no other member's layout holds beside the rest).
    """
    names = [_layout_names(m) for m in members]
    if any(n is None for n in names):  # layouts unknown: only equal sizes can be combined
        for i, m in enumerate(members[1:], 1):
            if m.obs_size != members[0].obs_size:
                raise ValueError(f"member {i} observes {m.obs_size} entries, member 0 {members[0].obs_size}, "
                                 "and a manifest has no observation_layout to match them by")
        return 0, [None] * len(members)
    wide = max(range(len(members)), key=lambda i: len(names[i]))
    pos = {n: j for j, n in enumerate(names[wide])}
    out: list[np.ndarray | None] = []
    for i, own in enumerate(names):
        missing = [n for n in own if n not in pos]
        if missing:
            raise ValueError(f"member {i}'s observation_layout has {', '.join(missing[:3])}, which member {wide}'s "
                             "(the widest) lacks: the members' observations must nest")
        idx = np.asarray([pos[n] for n in own], np.int64)
        out.append(None if np.array_equal(idx, np.arange(len(pos))) else idx)
    return wide, out


class Ensemble:
    """Mean of several policies' actions: the same interface as `Policy` (call, torque, sizes, manifest).

    The observation is the widest member's (`observation_layout`); a member with fewer
    entries gets its own, picked by name.
    """

    def __init__(self, manifest: dict[str, Any], members: list[Policy], folder: Path | None = None) -> None:
        if not members:
            raise ValueError("an ensemble needs at least one member")
        first = members[0]
        for i, m in enumerate(members[1:], 1):
            if m.action_size != first.action_size:
                raise ValueError(f"member {i} has {m.action_size} actions, member 0 {first.action_size}")
            if not np.array_equal(m.action_scale, first.action_scale) or m.action_names != first.action_names:
                raise ValueError(f"member {i}'s action names or scale differ from member 0's")
        self.widest, self.obs_index = observation_index(members)
        self.observation_layout = members[self.widest].observation_layout
        if manifest.get("observation_layout", self.observation_layout) != self.observation_layout:
            raise ValueError(f"the ensemble's observation_layout is not member {self.widest}'s, the widest member's")
        self.manifest = manifest
        self.folder = folder
        self.members = members
        self.obs_size, self.action_size = members[self.widest].obs_size, first.action_size
        self.action_scale, self.action_names = first.action_scale, first.action_names
        self.action_unit = first.action_unit
        if any(not np.array_equal(m.action_expo, first.action_expo) for m in members):
            raise ValueError("ensemble members drive with different action curves (manifest drive.action_expo)")
        self.action_expo = first.action_expo

    def __call__(self, obs: Any) -> np.ndarray:
        """Mean of the members' actions (each in [-1, 1], so the mean is too)."""
        x = np.asarray(obs, np.float64)
        if x.shape[-1] != self.obs_size:
            raise ValueError(f"observation has {x.shape[-1]} entries, the ensemble expects {self.obs_size}")
        return np.mean([m(x if idx is None else x[..., idx]) for m, idx in zip(self.members, self.obs_index)], axis=0)

    def torque(self, obs: Any) -> np.ndarray:
        """Physical command: action * action scale (through the driver's action curve)."""
        return action_curve(self(obs), self.action_expo) * self.action_scale


def _read_manifest(folder: Path) -> dict[str, Any]:
    man_path = folder / "manifest.json"
    if not man_path.is_file():
        raise FileNotFoundError(f"policy file {man_path} does not exist")
    try:
        manifest = json.loads(man_path.read_text())
    except json.JSONDecodeError as err:
        raise ConfigError(f"{man_path}: not valid JSON: {err}") from None
    if not isinstance(manifest, dict) or manifest.get("format") not in (FORMAT, ENSEMBLE_FORMAT):
        got = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ConfigError(f"{man_path}: format is {got!r}, expected {FORMAT!r} or {ENSEMBLE_FORMAT!r}")
    return manifest


def load(folder: str | Path) -> Policy | Ensemble:
    """Read `folder`/manifest.json and `folder`/actor.npz (pickle disabled), or an ensemble's member folders."""
    folder = Path(folder)
    manifest = _read_manifest(folder)
    if manifest["format"] == ENSEMBLE_FORMAT:
        names = manifest.get("members")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) and "/" not in n for n in names):
            raise ConfigError(f"{folder / 'manifest.json'}: 'members' must be a non-empty list of member folder names")
        members = []
        for name in names:
            member = load(folder / name)
            if isinstance(member, Ensemble):
                raise ConfigError(f"{folder / name}: an ensemble member must be a single policy, not an ensemble")
            members.append(member)
        try:
            return Ensemble(manifest, members, folder)
        except ValueError as err:
            raise ConfigError(f"{folder / 'manifest.json'}: {err}") from None
    man_path, npz_path = folder / "manifest.json", folder / "actor.npz"
    if not npz_path.is_file():
        raise FileNotFoundError(f"policy file {npz_path} does not exist")
    try:
        with np.load(npz_path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as err:
        raise ConfigError(f"{npz_path}: unreadable: {err}") from None
    try:
        return Policy(manifest, arrays, folder)
    except KeyError as err:
        raise ConfigError(f"{folder}: policy is missing {err}") from None
    except ValueError as err:
        raise ConfigError(f"{man_path}: {err}") from None
