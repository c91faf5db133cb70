"""`Config`: every DDPG / TD3 hyperparameter, with the paper's values as defaults.

Paper (Rose, Bazzocchi & Nejat 2021): three hidden ReLU layers in actor and critic, tanh actor
output, Adam 1e-3 for both, gamma 0.99, tau 0.001, Gaussian action noise sigma 0.3. The paper
gives no widths, batch size, buffer size or warm-up; our choices are documented per field.
Build from TOML with `exojax.config.from_dict(Config, table)`.
"""

from __future__ import annotations

import dataclasses
from typing import Literal


@dataclasses.dataclass(frozen=True)
class Config:
    """DDPG / TD3 hyperparameters (frozen; validated on construction).

    Structural fields (widths, num_envs, batch_size, ...) shape the compiled program.
    The scalar fields listed in `SWEEPABLE` are carried as arrays in the train state
    (`TrainState.hparams`), so a sweep can vmap over them in one compiled program.
    """

    # Networks. Paper: 3 hidden ReLU layers, widths unstated. On a CPU the gradient updates set
    # the pace and their cost grows ~quadratically with width (updates/s per width:
    # docs/benchmarks.md, `exojax bench agent`). 128 is the middle ground, ample for a
    # ~30-number observation and 3-6 actions; use (256, 256, 256) on a GPU.
    actor_hidden: tuple[int, ...] = (128, 128, 128)
    critic_hidden: tuple[int, ...] = (128, 128, 128)
    # Optimisation (paper values).
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99
    tau: float = 0.001
    # Exploration (paper: Gaussian sigma 0.3, then clip to [-1, 1]).
    exploration: Literal["gaussian", "ou"] = "gaussian"
    noise_sigma: float = 0.3
    ou_theta: float = 0.15  # OU mean reversion per unit time (Lillicrap et al. 2016)
    ou_dt: float = 1e-2  # OU time step (the 100 Hz control step)
    # TD3 options (off = plain DDPG, the paper's method).
    twin_critics: bool = False
    target_noise: float = 0.0  # target policy smoothing sigma (TD3: 0.2)
    target_noise_clip: float = 0.5
    policy_delay: int = 1  # actor + target update every k critic updates (TD3: 2)
    # Observation normalisation (running mean / var, frozen within one iteration's updates).
    normalize_observations: bool = False
    obs_clip: float = 10.0  # clip of the normalised observation (only when normalising)
    # Data collection / replay. Paper: one env, one update per step (UTD 1), 2 M steps.
    # Default: 16 envs x 4 updates per iteration = UTD 1/4: on a CPU the updates set the
    # pace (docs/benchmarks.md), so a UTD below 1 buys env throughput at a modest sample cost.
    num_envs: int = 16
    updates_per_iteration: int = 4
    batch_size: int = 256
    buffer_size: int = 1_000_000  # paper's 2 M-step run fits half of it; 1 M is DDPG's usual
    warmup_steps: int = 5_000  # env steps (all envs) of uniform random actions, no updates

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            if len(widths) < 1 or any(w < 1 for w in widths):
                raise ValueError(f"{name} must be a non-empty list of positive widths, got {widths}")
        positive = ("actor_lr", "critic_lr", "num_envs", "updates_per_iteration", "batch_size",
                    "buffer_size", "policy_delay", "ou_dt", "obs_clip")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("gamma", "tau"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        for name in ("noise_sigma", "target_noise", "target_noise_clip", "ou_theta", "warmup_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.exploration not in ("gaussian", "ou"):
            raise ValueError(f"exploration must be 'gaussian' or 'ou', got {self.exploration!r}")
        if self.buffer_size < self.num_envs:
            raise ValueError(f"buffer_size ({self.buffer_size}) must be >= num_envs ({self.num_envs})")

    @property
    def utd(self) -> float:
        """Update-to-data ratio: gradient updates per env step."""
        return self.updates_per_iteration / self.num_envs

    def replace(self, **changes: object) -> "Config":
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


# Scalars carried as arrays in the train state, vmappable in a sweep.
SWEEPABLE: tuple[str, ...] = (
    "actor_lr", "critic_lr", "gamma", "tau", "noise_sigma", "target_noise", "target_noise_clip",
)
