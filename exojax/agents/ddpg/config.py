"""`Config`: every DDPG / TD3 hyperparameter. `Config()` is the recipe we recommend for a new
env; `Config.paper()` is the paper's algorithm.

Paper (Rose, Bazzocchi & Nejat 2021): three hidden ReLU layers in actor and critic, tanh actor
output, Adam 1e-3 for both, gamma 0.99, tau 0.001, Gaussian action noise sigma 0.3, plain DDPG.
`Config()` keeps its networks, learning rates, gamma, noise and one update per env step and
adds TD3's three options (twin critics, target policy smoothing, delayed actor; Fujimoto et al.
2018) with TD3's tau and observation normalisation, which on the exo env track better than the
paper's algorithm (docs/results). On brax's MJX inverted_pendulum, 50 k env steps, `Config()`'s
deterministic policy balances the pole for 1000 steps in 5 of 6 seeds, `Config.paper()`'s in 4
(`experiments/brax_recipe.py`, docs/results/learner/brax_recipe*.csv). The paper gives no
widths, batch size, buffer size or warm-up; our choices are documented per field. Build from
TOML with `exojax.config.from_dict(Config, table)`.
"""

from __future__ import annotations

import dataclasses
import math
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
    # Optimisation (paper values, but tau: TD3's 0.005, so the targets follow within ~200 updates
    # instead of the paper's 0.001, ~1,000).
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99
    tau: float = 0.005
    # Exploration (paper: Gaussian sigma 0.3, then clip to [-1, 1]).
    exploration: Literal["gaussian", "ou"] = "gaussian"
    noise_sigma: float = 0.3
    ou_theta: float = 0.15  # OU mean reversion per unit time (Lillicrap et al. 2016)
    ou_dt: float = 1e-2  # OU time step (the 100 Hz control step)
    # TD3 options (on; off = plain DDPG, the paper's method): they counter DDPG's Q over-estimation.
    twin_critics: bool = True
    target_noise: float = 0.2  # target policy smoothing sigma (0 = off)
    target_noise_clip: float = 0.5
    policy_delay: int = 2  # actor + target update every k critic updates (1 = every update)
    # Observation normalisation (running mean / var, frozen within one iteration's updates): an
    # env's observation mixes units whose scales differ by orders of magnitude.
    normalize_observations: bool = True
    obs_clip: float = 10.0  # clip of the normalised observation (only when normalising)
    # Data collection / replay. Paper: one env, one update per step (UTD 1), 2 M steps.
    # Default: 16 envs x 16 updates per iteration = UTD 1, the paper's ratio: on a new env the
    # samples are what a short run lacks (brax_recipe.csv: UTD 1/4 balanced the pendulum in 1 of 3
    # seeds at 50 k env steps). On a CPU the updates set the pace (docs/benchmarks.md), so a
    # long run buys env throughput with a lower UTD (the exo experiments: 64 envs x 8 updates).
    num_envs: int = 16
    updates_per_iteration: int = 16
    batch_size: int = 256
    buffer_size: int = 1_000_000  # paper's 2 M-step run fits half of it; 1 M is DDPG's usual
    warmup_steps: int = 5_000  # env steps (all envs) of uniform random actions, no updates
    # Learner options beyond the paper (each off by default; off is bitwise the paper's method).
    # n-step returns: the critic regresses to r_t + ... + gamma^(k-1) r_(t+k-1) + gamma^k Q'(s_(t+k)),
    # k = n_step, or fewer where the episode ended inside the window (k counts up to and including
    # its last step; a time limit bootstraps from the final observation, a termination does not).
    # Rewards propagate k times faster, at the price of a bias from the exploration actions inside
    # the window (no off-policy correction, as in FastTD3); 3 is the usual choice. Built on
    # insertion from a per-env window of the last n_step - 1 transitions kept in the train state,
    # so each transition reaches the buffer n_step - 1 iterations after it happened.
    n_step: int = 1
    # LayerNorm after every hidden Dense (before the ReLU) in actor and critic: keeps the critic's
    # features bounded, which lets it train at a higher UTD without diverging (CrossQ, FastTD3).
    # The export manifest carries it and the numpy loader reproduces it.
    layer_norm: bool = False
    # Per-env exploration sigma [lo, hi]: each env draws its sigma uniformly from the range once,
    # from the run's key (stream "sigma"), and keeps it for the whole run, so the batch explores at
    # several noise levels at once (FastTD3) instead of one hand-tuned sigma. Replaces noise_sigma
    # (which then has no effect, also in sweeps); a noise schedule multiplies it.
    noise_sigma_range: tuple[float, float] | None = None
    # Schedules over the run: "constant" (off), "linear" or "cosine" decay from the initial value to
    # floor x initial at `schedule_env_steps`, held there after. The learning-rate factor follows the
    # gradient-update count (both networks), the noise factor the env-step count (it scales sigma,
    # or the per-env sigmas). A decaying step size and noise trade early progress for a quieter
    # final policy.
    lr_schedule: Literal["constant", "linear", "cosine"] = "constant"
    lr_floor: float = 0.1  # fraction of actor_lr / critic_lr at schedule_env_steps
    noise_schedule: Literal["constant", "linear", "cosine"] = "constant"
    noise_floor: float = 0.1  # sigma multiplier at schedule_env_steps
    # The run length the schedules decay over, in env steps over all envs. 0 = unset: an
    # experiment fills it with train.num_env_steps; a schedule needs it > 0 when the agent is used
    # directly (pass the num_env_steps given to `ddpg.train`).
    schedule_env_steps: int = 0
    # Decoupled weight decay (AdamW, Loshchilov & Hutter 2019) on every actor and critic parameter:
    # p <- p - lr (adam_step + weight_decay p). 0 = plain Adam. Pulls unused weights toward zero, a
    # mild regulariser against critic over-fitting to the replay data.
    weight_decay: float = 0.0
    # Critic: "mse" regresses a scalar Q to the TD target (the paper's); "c51" learns the return's
    # distribution as probabilities on `num_atoms` fixed atoms evenly spaced over [v_min, v_max]
    # (Bellemare et al. 2017, as in FastTD3, whose default critic it is), trained by cross-entropy
    # (critic_loss) to the projected target distribution; Q is its expected value (q_mean). The
    # cross-entropy's scale does not grow with the return's, unlike the squared TD error. Targets
    # outside the support land on its end atoms, so the range must cover the returns the reward can
    # reach. Defaults are FastTD3's: 101 atoms on [-250, 250]. The exo's reward is <= 0 and q_mean
    # falls to about -31 in a default run (docs/results/torque), so a range like [-100, 0] spends
    # the atoms better there. num_atoms, v_min and v_max shape the compiled program (not sweepable);
    # "mse" ignores them.
    critic_type: Literal["mse", "c51"] = "mse"
    num_atoms: int = 101
    v_min: float = -250.0
    v_max: float = 250.0
    # Action smoothness (CAPS, Mysore et al. 2021): the actor's loss adds
    # smooth_temporal * |mu(s) - mu(s')|^2 (s' the transition's next observation, n steps ahead with
    # n-step returns) and smooth_spatial * |mu(s) - mu(s + e)|^2, e ~ N(0, smooth_sigma^2) in
    # normalised observation units. A tracking policy that stands on a stiff driver turns every
    # jitter of its output into tracking error; the penalty keeps its output still where acting does
    # not pay. 0 = off. Both are sweepable once the base config turns them on (> 0).
    smooth_temporal: float = 0.0
    smooth_spatial: float = 0.0
    smooth_sigma: float = 0.05
    # Per action dimension weights of both penalties' squared differences (one value per action,
    # >= 0); None weighs every dimension 1. Lets one joint be held still (the exo's ankle, say) while
    # the others act freely. Shapes the compiled program, so it is not sweepable.
    smooth_weights: tuple[float, ...] | None = None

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
        for name in ("gamma", "tau", "lr_floor", "noise_floor"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        for name in ("noise_sigma", "target_noise", "target_noise_clip", "ou_theta", "warmup_steps",
                     "schedule_env_steps", "weight_decay", "smooth_temporal", "smooth_spatial", "smooth_sigma"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.exploration not in ("gaussian", "ou"):
            raise ValueError(f"exploration must be 'gaussian' or 'ou', got {self.exploration!r}")
        if not 1 <= self.n_step <= 5:
            raise ValueError(f"n_step must be in [1, 5], got {self.n_step}")
        if self.noise_sigma_range is not None:
            r = tuple(float(x) for x in self.noise_sigma_range)
            if len(r) != 2 or not 0.0 <= r[0] <= r[1]:
                raise ValueError(f"noise_sigma_range must be [lo, hi] with 0 <= lo <= hi, got {list(r)}")
            object.__setattr__(self, "noise_sigma_range", r)  # a list from Python code: keep Config hashable
        for name in ("lr_schedule", "noise_schedule"):
            if getattr(self, name) not in SCHEDULES:
                raise ValueError(f"{name} must be one of {', '.join(SCHEDULES)}, got {getattr(self, name)!r}")
        if self.smooth_weights is not None:
            w = tuple(float(x) for x in self.smooth_weights)
            if not w or any(not (x >= 0.0 and math.isfinite(x)) for x in w):
                raise ValueError(f"smooth_weights must be a non-empty list of finite weights >= 0, got {list(w)}")
            object.__setattr__(self, "smooth_weights", w)  # a list from TOML: keep Config hashable
        if self.critic_type not in CRITIC_TYPES:
            raise ValueError(f"critic_type must be one of {', '.join(CRITIC_TYPES)}, got {self.critic_type!r}")
        if self.num_atoms < 2:
            raise ValueError(f"num_atoms must be >= 2, got {self.num_atoms}")
        if not (math.isfinite(self.v_min) and math.isfinite(self.v_max) and self.v_min < self.v_max):
            raise ValueError(f"v_min must be below v_max (both finite), got v_min = {self.v_min}, v_max = {self.v_max}")
        if self.buffer_size < self.num_envs:
            raise ValueError(f"buffer_size ({self.buffer_size}) must be >= num_envs ({self.num_envs})")

    @classmethod
    def paper(cls, **changes: object) -> "Config":
        """The paper's algorithm: plain DDPG, tau 0.001, Gaussian sigma 0.3, raw observations (plus
        `changes`); where the paper gives no value (widths, envs, batch), the fields' defaults."""
        base = dict(tau=0.001, noise_sigma=0.3, exploration="gaussian", twin_critics=False, target_noise=0.0,
                    policy_delay=1, normalize_observations=False)
        return cls(**{**base, **changes})

    @property
    def scheduled(self) -> bool:
        """True when a learning-rate or noise schedule is on (they need `schedule_env_steps`)."""
        return self.lr_schedule != "constant" or self.noise_schedule != "constant"

    def check_schedule(self) -> None:
        """Raise ValueError when a schedule is on but its length `schedule_env_steps` is unset."""
        if self.scheduled and self.schedule_env_steps < 1:
            on = [n for n in ("lr_schedule", "noise_schedule") if getattr(self, n) != "constant"]
            raise ValueError(f"{' and '.join(on)} {'needs' if len(on) == 1 else 'need'} schedule_env_steps > 0 "
                             "(the run length in env steps; "
                             "an experiment sets it from train.num_env_steps)")

    @property
    def distributional(self) -> bool:
        """True with the C51 critic (`critic_type = "c51"`)."""
        return self.critic_type == "c51"

    @property
    def smoothing(self) -> bool:
        """True when the actor's loss carries the smoothness terms (smooth_temporal or smooth_spatial > 0)."""
        return self.smooth_temporal > 0.0 or self.smooth_spatial > 0.0

    @property
    def sweepable(self) -> tuple[str, ...]:
        """The scalars this config carries in its train state: SWEEPABLE, less the smoothness
        weights when smoothing is off (so runs without it keep their state and program)."""
        return SWEEPABLE if self.smoothing else tuple(k for k in SWEEPABLE if k not in SMOOTHNESS)

    @property
    def utd(self) -> float:
        """Update-to-data ratio: gradient updates per env step."""
        return self.updates_per_iteration / self.num_envs

    def replace(self, **changes: object) -> "Config":
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


SCHEDULES: tuple[str, ...] = ("constant", "linear", "cosine")
CRITIC_TYPES: tuple[str, ...] = ("mse", "c51")

# Scalars carried as arrays in the train state, vmappable in a sweep.
SWEEPABLE: tuple[str, ...] = (
    "actor_lr", "critic_lr", "gamma", "tau", "noise_sigma", "target_noise", "target_noise_clip",
    "smooth_temporal", "smooth_spatial",
)
SMOOTHNESS: tuple[str, ...] = ("smooth_temporal", "smooth_spatial")
