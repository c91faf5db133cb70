"""One run folder's training (`exojax train`): train (`exojax.pipeline.training_attempt`), then export the policy.

The learning itself is `ddpg.init` + one compiled `ddpg.make_train_chunk` (iterations fused
under lax.scan, one SPMD program over the device mesh); the host loop (`ddpg.run_chunks`, driven by
`training_attempt.TrainingAttempt`) only runs between chunks. The chunk is compiled ahead of time
(`lower().compile()`), so compile time is measured and reported apart from training time. A
resumed run restores the whole TrainState from the newest checkpoint and continues with
the same chunking: its final state is bitwise the state of an uninterrupted run (replay
buffer included; with train.save_buffer = false the buffer restarts empty and the resumed
run differs). With train.eval_every the validation protocol runs between chunks
(`exojax.pipeline.validation`); it changes nothing in the training, and the best params of
train.export = "best" are kept in the checkpoints.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from exojax import __version__
from exojax.experiment import ExperimentConfig, make_env, save_resolved
from exojax.pipeline import policy_io
from exojax.pipeline import runs
from exojax.pipeline import tensorboard as tb
from exojax.pipeline.training_attempt import STDERR, Member, RunLog, TrainingAttempt, AttemptResult


def train_run_folder(run_dir: Path, cfg: ExperimentConfig, *, resume: bool, require_checkpoint: bool = False,
                stop_after: int | None = None, progress: str | None = None, stream: TextIO | None = STDERR,
                argv: list[str] | None = None) -> AttemptResult:
    """Train (or continue) the run in `run_dir` to `cfg.train.num_env_steps` (whole chunks).

    resume: continue from the newest checkpoint if there is one (require_checkpoint: refuse
    when there is none). stop_after: stop after that many chunks of this call (checkpointed;
    continue with resume). Writes config.toml, run.json, metrics.csv, train.log,
    checkpoints/ and, when training is complete, policy/ (and tensorboard/ with train.tensorboard;
    with train.eval_every also the val_* columns of metrics.csv and val_curve.png).
    """
    tb.require(cfg.train.tensorboard)  # before anything is written or compiled
    import jax

    from exojax.agents import ddpg

    run_dir.mkdir(parents=True, exist_ok=True)
    log = RunLog(run_dir / runs.LOG, stream)
    if runs.writes_here() and not (run_dir / runs.CONFIG).is_file():
        save_resolved(cfg, run_dir / runs.CONFIG)
    env = make_env(cfg.env)
    val = None
    if cfg.train.eval_every:
        from exojax.eval.validation import Validator
        from exojax.pipeline.validation import TrainingValidation

        val = TrainingValidation(cfg, env, Validator(cfg))
    attempt = TrainingAttempt(run_dir, cfg, [Member(run_dir, cfg, val)], env, stacked=False, log=log, command="train",
                      info=runs.read_run_json(run_dir))
    header = (f"exojax {__version__} train: run {run_dir} ({cfg.name}, seed {cfg.seed}), {jax.device_count()} XLA "
              f"{jax.devices()[0].platform} device(s)")
    state = attempt.start(resume=resume, require_checkpoint=require_checkpoint, argv=argv, header=header,
                          restart_hint=f"start the run again with `exojax train --config {run_dir / runs.CONFIG} "
                                       "--out NEW_FOLDER`")
    state, complete = attempt.train(state, stop_after=stop_after, progress=progress)
    if not complete:
        return attempt.finish("stopped")
    params = ddpg.unreplicate(state.params)
    env_steps = ddpg.env_steps_of(state)
    step, selected = attempt.done_iters, None
    if val is not None:
        params, step, env_steps, selected = val.export_choice(params, step, env_steps)
        if val.summary() is not None:
            attempt.info["export"] = val.summary()
    if not runs.writes_here():  # process 0 exports the policy of the folder every process trained
        return attempt.finish("complete")
    folder, what = policy_io.export_safely(params, cfg, env, run_dir / runs.POLICY, step=step, env_steps=env_steps,
                                           selected=selected)
    chosen = f", the best validation at env step {env_steps:,d}" if selected else ""
    log(f"policy {what}: {folder} (actor.npz + manifest.json{chosen})")
    return attempt.finish("complete")
