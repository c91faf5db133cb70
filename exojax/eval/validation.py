"""The validation protocol run during training (`train.eval_every`): built and compiled once, then
called with the actor of the moment.

The episodes are those of `exojax evaluate --stage val` with the training-time sizes: the
validation set (`eval.validation_set`) with Stage 2's protocol and timing, seeded by
`eval.seed`, `train.eval_scales` x `train.eval_repetitions` episodes per pattern. The same
protocol (`exojax.eval.protocol`), env, `policy` controller and rollout (`exojax.eval.rollout`)
as `exojax evaluate`, so a policy exported at an evaluation point and evaluated there with
these sizes gives the same numbers. It uses its own reset keys and never touches the train
state: training is the same with or without it.
"""

from __future__ import annotations

from typing import Any

from exojax.eval import tables
from exojax.eval.protocol import build_protocol


class Validator:
    """`validator(policy) -> {joint: MAE deg}` (mean over the protocol's episodes), one compiled rollout."""

    def __init__(self, cfg: Any, *, batch_size: int = 200, devices: list | None = None) -> None:
        """cfg: the run's ExperimentConfig (env, eval.seed / validation_set, train.eval_scales / eval_repetitions)."""
        from exojax import gait
        from exojax.eval import controllers as C
        from exojax.eval.rollout import Rollout, specs_of
        from exojax.eval.run import stage_pattern_set
        from exojax.sim.env import ExoGaitEnv

        desired = gait.load_set(cfg.env.desired_set)
        baseline = gait.load_set(cfg.env.baseline_set)
        held_out = gait.load_set(cfg.eval.validation_set)
        patterns = stage_pattern_set("val", desired, held_out, timing="assigned")
        u = cfg.env.user
        self.protocol = build_protocol("val", patterns, baseline, seed=cfg.eval.seed, kp_range=u.kp_range,
                                       kd_range=u.kd_range, torque_limit_range=u.torque_limit_range,
                                       scales=tuple(cfg.train.eval_scales), repetitions=cfg.train.eval_repetitions)
        self.env = ExoGaitEnv(C.env_config_for("policy", cfg.env), desired=patterns, baseline=baseline)
        self.rollout = Rollout(self.env, C.policy_fn, specs_of(self.protocol), seed=cfg.eval.seed,
                               batch_size=batch_size, devices=devices)
        self.joints = self.rollout.joints

    def __len__(self) -> int:
        return len(self.protocol)

    @property
    def trace_count(self) -> int:
        """How often the episode was traced (1 after any number of calls)."""
        return self.rollout.trace_count

    def __call__(self, policy: Any) -> dict[str, float]:
        """MAE per tracked joint (degrees) of `policy` (an `exojax.policy.Policy`, e.g. `policy_io.policy_of`)."""
        from exojax.eval import controllers as C

        ctrl = C.policy_of(self.env, policy)
        result = self.rollout(ctrl.params)
        episodes = result.episode_rows(self.protocol.rows)
        return {r["joint"]: r["mae_deg_mean"] for r in tables.overall(episodes, self.joints)}
