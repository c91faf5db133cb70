"""Gradient fine-tuning of a trained actor through a differentiable simulator (analytic policy gradients).

Short-horizon backpropagation through the env's physics (as in SHAC, Xu et al. 2022, and
brax's APG), from states on the actor's own trajectories; for any brax `Env` whose step JAX
can differentiate (MJX's is, with a one-iteration constraint solver).

Public API:
- `Config`: horizon, envs, updates, learning rate, gradient clip, loss, how objectives combine (config.py).
- `init(env, apply_fn, params, config, *, seed, spread_steps) -> State` (leading axis = local devices).
- `make_chunk(env, apply_fn, loss_fn, config, updates, value_fn=None) -> chunk(state) -> (state, metrics)`;
  run it with `exojax.agents.ddpg.run_chunks`, the one host loop. `value_fn(params, end state)`:
  the loss expected after the horizon (SHAC's tail, weighted by `config.value_weight`).
- `SurrogateGradient(differentiable, forward)`: an env whose steps take `forward`'s values and
  `differentiable`'s derivatives (the accurate trajectory, gradients from the model JAX can
  differentiate).
- `gradient_stats(env, apply_fn, loss_fn, params, states, horizon)`: NaN share, norms and
  signal-to-noise of per-env gradients (the fine-tune's diagnostic).
"""

from exojax.agents.apg.config import Config
from exojax.agents.apg.train import (AXIS, State, SurrogateGradient, ValueFn, gradient_stats, init, make_chunk,
                                    min_norm_weights, optimizer, rollout_loss, simplex_projection, spread)

__all__ = ["Config", "State", "AXIS", "init", "make_chunk", "gradient_stats", "optimizer", "rollout_loss", "spread",
           "simplex_projection", "min_norm_weights", "SurrogateGradient", "ValueFn"]
