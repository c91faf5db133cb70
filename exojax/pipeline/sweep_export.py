"""`exojax sweep` after training: each member's checkpoint, policy/ and run.json, then its evaluation."""

from __future__ import annotations

import math
from typing import Any

from exojax.pipeline import policy_io, runs
from exojax.pipeline.training_attempt import TrainingAttempt, member_tree


def export_members(attempt: TrainingAttempt, state: Any) -> None:
    """Give every member folder its own checkpoint (single-run layout) and policy/, as `exojax train` does."""
    import jax

    from exojax.agents import ddpg

    cfg = attempt.cfg
    for i, m in enumerate(attempt.members):
        mstate = member_tree(state, i, stacked=True)
        ckdir = m.dir / runs.CHECKPOINTS
        step = ddpg.iteration_of(mstate)
        if ddpg.latest_step(ckdir) != step:  # a resumed sweep may have saved it before it stopped
            ddpg.save(ckdir, mstate, config=m.cfg.agent, metrics=m.rows, keep=cfg.train.keep_checkpoints,
                      save_buffer=cfg.train.save_buffer, **(m.val.checkpoint_args() if m.val is not None else {}))
        params = ddpg.unreplicate(mstate.params)  # gathered on every process (collectives: all take part)
        env_steps = ddpg.env_steps_of(mstate)
        if not attempt.writer:  # the checkpoint above is every process's; the files below are process 0's
            continue
        mstep, selected, extra = step, None, {}
        if m.val is not None:
            params, mstep, env_steps, selected = m.val.export_choice(params, step, env_steps)
            extra = {"export": m.val.summary()} if m.val.summary() is not None else {}
        policy_io.export_safely(params, m.cfg, attempt.env, m.dir / runs.POLICY, step=mstep, env_steps=env_steps,
                                selected=selected)
        runs.write_run_json(m.dir, {"exojax_version": m.cfg.exojax_version, "jax_version": jax.__version__,
                                    "devices": attempt.info["devices"], "status": "complete",
                                    "sweep": str(attempt.root), "member": i, **extra})
    attempt.log(f"exported {len(attempt.members)} policies to {attempt.root / runs.MEMBERS}/<k>/policy")


def evaluate_members(attempt: TrainingAttempt, members: list[dict[str, Any]], stages: tuple[int | str, ...],
                     evaluate_run: Any) -> list[dict[str, Any]]:
    """Per member: {**member, "mae": {source: {joint: MAE deg}}, "final_return"}; source train = the last chunk's
    training episodes, stage<s> / val = `evaluate_run` on the member's policy (skipped when it is None)."""
    from exojax.eval.protocol import stage_prefix

    results = []
    for mem, m in zip(members, attempt.members):
        last = m.rows[-1] if m.rows else {}
        mae = {"train": {j: float(last.get(f"mae_{j}_deg", math.nan)) for j in attempt.joints}}
        if evaluate_run is not None:
            res = evaluate_run(m.dir, stages=stages, controller="policy", engine="mjx")
            for s in stages:
                mae[stage_prefix(s)] = runs.eval_overall(res, m.dir, s)
            attempt.log(f"evaluated member {mem['member']} (seed {mem['seed']}, {mem['hparams']})")
        results.append({**mem, "mae": mae, "final_return": last.get("episode_return", math.nan)})
    return results
