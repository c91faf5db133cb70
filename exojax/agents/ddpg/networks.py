"""Actor and critic MLPs (flax linen) and the network description saved beside params.

Actor: obs -> hidden ReLU layers -> Dense(action_size) -> tanh, so actions lie in [-1, 1].
Critic: concat(obs, action) -> hidden ReLU layers -> Dense(1) (linear Q), or Dense(num_atoms)
logits of the return's distribution for the C51 critic (`distributional`). Twin critics
(TD3) are the same module with parameters stacked on a leading axis of length 2, applied
with `jax.vmap`, so one code path serves 1 or 2 critics. Final layers start at
U(-3e-3, 3e-3) (Lillicrap et al. 2016) so initial actions and Q values are near zero.
With `layer_norm`, every hidden layer is Dense -> LayerNorm (`ln_<i>`, flax defaults: epsilon
1e-6, learned scale and bias) -> ReLU.
"""

from __future__ import annotations

from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


def _small_uniform(scale: float = 3e-3):
    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -scale, scale)

    return init


LN_EPSILON = 1e-6  # flax.linen.LayerNorm's default, written into exported manifests


def _trunk(x: jax.Array, hidden: Sequence[int], layer_norm: bool) -> jax.Array:
    """Hidden layers (call inside a compact module): Dense [-> LayerNorm] -> ReLU each."""
    for i, width in enumerate(hidden):
        x = nn.Dense(width, name=f"hidden_{i}")(x)
        if layer_norm:
            x = nn.LayerNorm(epsilon=LN_EPSILON, name=f"ln_{i}")(x)
        x = nn.relu(x)
    return x


class Actor(nn.Module):
    """Deterministic policy mu(obs) in [-1, 1]^action_size."""

    hidden: Sequence[int]
    action_size: int
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = _trunk(obs, self.hidden, self.layer_norm)
        return jnp.tanh(nn.Dense(self.action_size, kernel_init=_small_uniform(), name="out")(x))


class Critic(nn.Module):
    """Q(obs, action), a scalar per row; with `atoms` > 0 the logits over that many return atoms
    per row (the C51 critic, `exojax.agents.ddpg.distributional`), shape (..., atoms)."""

    hidden: Sequence[int]
    layer_norm: bool = False
    atoms: int = 0  # 0: scalar Q

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = _trunk(jnp.concatenate([obs, action], axis=-1), self.hidden, self.layer_norm)
        if self.atoms:  # near-zero logits at the start: a near-uniform distribution over the atoms
            return nn.Dense(self.atoms, kernel_init=_small_uniform(), name="out")(x)
        return nn.Dense(1, kernel_init=_small_uniform(), name="out")(x)[..., 0]


def actor_layers(hidden: Sequence[int]) -> list[str]:
    """Dense layer names of the actor, input to output (the order `export` writes)."""
    return [f"hidden_{i}" for i in range(len(hidden))] + ["out"]


def norm_layers(hidden: Sequence[int], layer_norm: bool) -> list[str]:
    """LayerNorm names of a network (one per hidden layer with `layer_norm`, else none)."""
    return [f"ln_{i}" for i in range(len(hidden))] if layer_norm else []


def init_critics(critic: Critic, key: jax.Array, n: int, obs_size: int, action_size: int) -> Any:
    """Parameters of `n` independent critics stacked on a leading axis."""
    keys = jax.random.split(key, n)
    obs = jnp.zeros((1, obs_size))
    act = jnp.zeros((1, action_size))
    return jax.vmap(lambda k: critic.init(k, obs, act))(keys)


def apply_critics(critic: Critic, params: Any, obs: jax.Array, action: jax.Array) -> jax.Array:
    """Q values of every stacked critic: shape (n_critics, batch), or (n_critics, batch, atoms) logits."""
    return jax.vmap(critic.apply, in_axes=(0, None, None))(params, obs, action)


def network_spec(obs_size: int, action_size: int, actor_hidden: Sequence[int], critic_hidden: Sequence[int],
                 n_critics: int, layer_norm: bool = False, support: tuple[int, float, float] | None = None
                 ) -> dict[str, Any]:
    """JSON-able description of both networks (saved next to params and in exports).

    support: (num_atoms, v_min, v_max) of a C51 critic, whose output is that many logits.
    """
    spec = {
        "obs_size": int(obs_size),
        "action_size": int(action_size),
        "actor": {"hidden": [int(w) for w in actor_hidden], "activation": "relu", "output_activation": "tanh",
                  "layers": actor_layers(actor_hidden)},
        "critic": {"hidden": [int(w) for w in critic_hidden], "activation": "relu", "output_activation": "linear",
                   "inputs": "concat(obs, action)", "count": int(n_critics)},
    }
    if layer_norm:  # only when on, so the spec of a plain MLP stays as it was
        for net in ("actor", "critic"):
            spec[net] |= {"layer_norm": True, "layer_norm_epsilon": LN_EPSILON}
    if support is not None:  # likewise
        atoms, v_min, v_max = support
        spec["critic"] |= {"output": "c51 logits", "num_atoms": int(atoms), "v_min": float(v_min),
                           "v_max": float(v_max)}
    return spec
