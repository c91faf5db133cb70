"""Learning-rate and exploration-noise schedules: multipliers of the initial value (optax schedules).

A schedule decays 1 -> floor over its length ("linear" or "cosine") and holds the floor after;
"constant" has no factor at all (the step is then exactly the unscheduled one). The lr factor
counts gradient updates, the noise factor env steps; both end at `Config.schedule_env_steps`.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import optax

from exojax.agents.ddpg.config import Config

Factor = Callable[[jax.Array], jax.Array]


def factor(kind: str, floor: float, steps: int) -> Factor | None:
    """count -> multiplier, 1 at count 0 and `floor` from count `steps` on; None for "constant"."""
    if kind == "constant":
        return None
    steps = max(int(steps), 1)
    if kind == "linear":
        return optax.linear_schedule(1.0, floor, steps)
    if kind == "cosine":
        return optax.cosine_decay_schedule(1.0, steps, alpha=floor)
    raise ValueError(f"unknown schedule {kind!r}")


def total_updates(config: Config) -> int:
    """Gradient updates of a run of `schedule_env_steps` env steps (whole iterations, after warm-up).

    An iteration updates once its env steps reach warmup_steps (and, with n-step returns, once
    the first window is full: iteration n_step - 1 on).
    """
    iterations = math.ceil(config.schedule_env_steps / config.num_envs)
    first = max(math.ceil(config.warmup_steps / config.num_envs), config.n_step, 1)  # 1-based
    return max(iterations - first + 1, 1) * config.updates_per_iteration


def lr_factor(config: Config) -> Factor | None:
    """Multiplier of actor_lr and critic_lr by updates done; the last update of the run gets lr_floor."""
    if config.lr_schedule != "constant":
        config.check_schedule()
    return factor(config.lr_schedule, config.lr_floor, total_updates(config) - 1)


def noise_factor(config: Config) -> Factor | None:
    """Multiplier of the exploration sigma by env steps done (floor at schedule_env_steps)."""
    if config.noise_schedule != "constant":
        config.check_schedule()
    return factor(config.noise_schedule, config.noise_floor, config.schedule_env_steps)
