"""`AutoResetWrapper`, the training wrapper of any brax `Env` (the learner puts it on top).

`AutoResetWrapper(env)` wraps ONE (unbatched) brax `Env`; the trainer vmaps it. On the step
where an episode ends (`state.done == 1`) it

- resets that env with a fresh key derived from `state.info["rng"]` (a real `env.reset`, so
  every episode draws new randomness; an env without an `"rng"` info key gets one here),
- keeps the finished episode's last observation in `state.info["final_obs"]` (equal to
  `state.obs` on every other step), for bootstrapping truncated transitions,
- writes `state.info["episode_done"]` (1.0 / 0.0) and `state.info["episode"]` =
  {"return": sum of rewards, "length": steps, "<metric>": episode MEAN of every
  `state.metrics` entry} for the finished episode (the last finished episode's values stay
  there until the next one ends: mask with `episode_done`).

The returned state describes the *transition*: `reward`, `done`, `metrics` and
`info["truncation"]` are those of the step just taken, while `obs`, `pipeline_state` and every
other env info key belong to the new episode. The env's own info keys are kept intact. Per-env
episode lengths work because each env is reset independently.

Time limits for envs that lack one (brax's classic envs): put brax's
`brax.envs.wrappers.training.EpisodeWrapper` under it, or use `wrap_for_training`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper

# fold_in constant that derives a reset key from info["rng"]: distinct from any plain
# `split` the env itself may do on the same key.
_RESET_FOLD = 0x5E5E7
_ACCUM = "episode_accum"  # private running sums of the current episode


def _episode_stats(return_: jax.Array, length: jax.Array, metric_sums: dict[str, jax.Array]) -> dict[str, jax.Array]:
    denom = jnp.maximum(length, 1.0)
    out = {"return": return_, "length": length}
    out.update({k: v / denom for k, v in metric_sums.items()})
    return out


class AutoResetWrapper(Wrapper):
    """Resets a finished (unbatched) env in place, keeping `final_obs` and per-episode stats."""

    def reset(self, rng: jax.Array) -> State:
        """Reset the wrapped env and add the wrapper's info keys (all zero)."""
        env_key, own_key = jax.random.split(rng)
        state = self.env.reset(env_key)
        return self._add_keys(state, own_key)

    def _add_keys(self, state: State, own_key: jax.Array) -> State:
        info = dict(state.info)
        if "rng" not in info:
            info["rng"] = own_key
        zero = jnp.zeros_like(jnp.asarray(state.reward, jnp.float32))
        metric_zeros = {k: jnp.zeros_like(zero) for k in state.metrics}
        info["final_obs"] = state.obs
        info["episode_done"] = zero
        info[_ACCUM] = {"return": zero, "length": zero, "metrics": metric_zeros}
        info["episode"] = _episode_stats(zero, zero, metric_zeros)
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        """Step; where the episode ended, reset with a fresh key and publish its stats."""
        old_info = state.info
        # The full info goes down (brax's EpisodeWrapper reads its own "episode_done", which
        # has the same meaning as ours); only the env's own keys are taken back up.
        nstate = self.env.step(state, action)
        done = jnp.asarray(nstate.done, jnp.float32)
        reward = jnp.asarray(nstate.reward, jnp.float32)

        acc = old_info[_ACCUM]
        ret = acc["return"] + reward
        length = acc["length"] + 1.0
        msums = {k: acc["metrics"][k] + jnp.asarray(nstate.metrics[k], jnp.float32) for k in acc["metrics"]}
        finished = _episode_stats(ret, length, msums)
        episode = jax.tree.map(lambda new, old: jnp.where(done > 0, new, old), finished, old_info["episode"])

        # The reset key comes from the env's current rng (the wrapper's own one if the env
        # has none); after a reset the env (or we) carry a new one forward.
        rng = nstate.info.get("rng", old_info["rng"])
        reset_key, own_next = jax.random.split(jax.random.fold_in(rng, _RESET_FOLD))
        rstate = self.env.reset(reset_key)

        def pick(reset_leaf: Any, step_leaf: Any) -> Any:
            return jnp.where(done > 0, reset_leaf, step_leaf)

        reset_info = {k: v for k, v in rstate.info.items() if k not in _OWN_KEYS}
        missing = sorted(set(reset_info) - set(nstate.info))
        if missing:
            raise ValueError(
                f"{type(self.env).__name__}: step() drops info keys {missing} that reset() "
                "returns; AutoResetWrapper needs the same keys from both"
            )
        env_info = {k: nstate.info[k] for k in reset_info}
        new_info = jax.tree.map(pick, reset_info, env_info)
        # Transition flags stay those of the step just taken: the learner reads them.
        for flag in ("truncation",):
            if flag in env_info:
                new_info[flag] = env_info[flag]
        if "rng" not in reset_info:
            new_info["rng"] = jnp.where(done > 0, own_next, old_info["rng"])
        zero = jnp.zeros_like(ret)
        new_info["final_obs"] = nstate.obs
        new_info["episode_done"] = done
        new_info["episode"] = episode
        new_info[_ACCUM] = {
            "return": jnp.where(done > 0, zero, ret),
            "length": jnp.where(done > 0, zero, length),
            "metrics": {k: jnp.where(done > 0, zero, v) for k, v in msums.items()},
        }
        return nstate.replace(
            pipeline_state=jax.tree.map(pick, rstate.pipeline_state, nstate.pipeline_state),
            obs=pick(rstate.obs, nstate.obs),
            info=new_info,
        )


_OWN_KEYS = ("final_obs", "episode_done", "episode", _ACCUM)


def wrap_for_training(env: Env, episode_length: int | None = None) -> AutoResetWrapper:
    """`AutoResetWrapper(env)`, with brax's `EpisodeWrapper(episode_length)` under it if given."""
    if episode_length is not None:
        from brax.envs.wrappers.training import EpisodeWrapper

        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        env = EpisodeWrapper(env, episode_length, action_repeat=1)
    return AutoResetWrapper(env)


def has_autoreset(env: Env) -> bool:
    """True if `env` is or wraps an `AutoResetWrapper`."""
    while env is not None:
        if isinstance(env, AutoResetWrapper):
            return True
        env = getattr(env, "env", None)
    return False
