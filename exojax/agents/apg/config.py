"""`Config`: the hyperparameters of gradient fine-tuning through the simulator (`exojax.agents.apg`)."""

from __future__ import annotations

import dataclasses
from typing import Literal


@dataclasses.dataclass(frozen=True)
class Config:
    """Analytic-policy-gradient fine-tuning of a trained actor (frozen; validated on construction).

    Each update rolls `num_envs` envs `horizon` control steps with the current actor from where
    the last update left them, and differentiates the mean per-step loss through the physics.
    A trained actor is already close: a small learning rate and a clipped gradient keep the
    fine-tune a correction rather than a restart.
    """

    horizon: int = 16  # control steps differentiated through per update (short: long ones explode)
    num_envs: int = 32  # envs per update (split over the devices)
    num_updates: int = 600
    learning_rate: float = 3e-5  # Adam
    max_grad_norm: float = 1.0  # global-norm clip of each update's gradient
    # "mae": mean absolute tracking error, degrees (what the protocol reports);
    # "reward": minus the env's reward (the paper's tracking-plus-band loss).
    loss: Literal["mae", "reward"] = "mae"
    # How the objectives (with "mae": one per tracked joint) make one gradient: "sum" descends their
    # sum, which may trade one joint against another; "pareto" takes the min-norm point of the
    # convex hull of their gradients (MGDA), a direction that to first order lowers every joint.
    combine: Literal["sum", "pareto"] = "sum"
    # jax.checkpoint on each control step: the backward pass recomputes a step's physics instead
    # of keeping every substep's residuals (memory ~ horizon, not horizon x substeps).
    remat: bool = True
    # Whose physics the rollout follows: "differentiable" steps the one-iteration model itself;
    # "run" steps the run's own model (its solver iterations) and takes the one-iteration model's
    # derivatives at those states (SurrogateGradient), so the rollout follows the trajectories the
    # policy is evaluated on. Measured (docs/results/finetune): "run" tracked no better, cost 30 %
    # more and its gradients were ~280x larger before the clip, so the default is "differentiable".
    forward: Literal["run", "differentiable"] = "differentiable"
    chunk_updates: int = 10  # updates per compiled chunk (one progress / metrics row each)
    # SHAC's tail (Xu et al. 2022): add value_weight x a value function's estimate of the loss after the
    # horizon (from the end state, discounted to the start) to each rollout's loss, so a short horizon
    # still sees what its last actions cost later. `exojax finetune` takes the source run's DDPG critic;
    # 0: off (the horizon's own loss alone). With combine = "pareto" the tail is one more objective.
    value_weight: float = 0.0

    def __post_init__(self) -> None:
        for name in ("horizon", "num_envs", "num_updates", "chunk_updates"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"finetune.{name} = {v!r}: must be an integer >= 1")
        if not self.learning_rate > 0:
            raise ValueError(f"finetune.learning_rate = {self.learning_rate}: must be > 0")
        if not (self.value_weight >= 0 and self.value_weight < float("inf")):
            raise ValueError(f"finetune.value_weight = {self.value_weight}: must be finite and >= 0")
        if not self.max_grad_norm > 0:
            raise ValueError(f"finetune.max_grad_norm = {self.max_grad_norm}: must be > 0")
        if self.forward not in ("run", "differentiable"):
            raise ValueError(f"finetune.forward = {self.forward!r}: must be run or differentiable")
        if self.combine not in ("sum", "pareto"):
            raise ValueError(f"finetune.combine = {self.combine!r}: must be sum or pareto")
        if self.loss not in ("mae", "reward"):
            raise ValueError(f"finetune.loss = {self.loss!r}: must be mae or reward")
