"""`exojax sweep`'s training: every member in one vmapped program (`training_attempt.TrainingAttempt`, stacked).

Member k is a run folder `DIR/members/<k>/` (config.toml with its seed and grid values,
metrics.csv written chunk by chunk, tensorboard/ and val_curve.png where configured); the
sweep's own `DIR/checkpoints/` holds the whole stacked train state every
`train.checkpoint_every` chunks, so an interrupted sweep resumes from its newest intact
checkpoint bitwise as if it had not stopped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from exojax import __version__
from exojax.experiment import make_env, save_resolved
from exojax.pipeline import runs
from exojax.pipeline.training_attempt import STDERR, Member, RunLog, TrainingAttempt
from exojax.pipeline.sweep_folder import SweepSpec
from exojax.pipeline.sweep_grid import members_of


def member_folders(out: Path, spec: SweepSpec, members: list[dict[str, Any]], env: Any) -> list[Member]:
    """Each member's run folder (config.toml written once) and validation state; adds "dir" to `members`."""
    cfg = spec.cfg
    validator = None
    if cfg.train.eval_every:  # one compiled validation program, run for every member's actor in turn
        from exojax.eval.validation import Validator

        validator = Validator(cfg)
    folders = []
    for m in members:
        mc = cfg.replace(name=f"{cfg.name}-m{m['member']}", seed=m["seed"], agent=cfg.agent.replace(**m["hparams"]))
        d = out / runs.MEMBERS / str(m["member"])
        d.mkdir(parents=True, exist_ok=True)
        if runs.writes_here() and not (d / runs.CONFIG).is_file():
            save_resolved(mc, d / runs.CONFIG)
        m["dir"] = str(d.relative_to(out))
        val = None
        if validator is not None:
            from exojax.pipeline.validation import TrainingValidation

            val = TrainingValidation(mc, env, validator)
        folders.append(Member(d, mc, val))
    return folders


def train_sweep(out: Path, spec: SweepSpec, *, resume: bool, require_checkpoint: bool, stop_after: int | None,
                progress: str | None, argv: list[str] | None = None) -> tuple[TrainingAttempt, Any, bool]:
    """Train (or continue) every member of the sweep in `out`; (the attempt, final stacked state, complete)."""
    import jax

    log = RunLog(out / runs.SWEEP_LOG, STDERR)
    if runs.writes_here() and not (out / runs.SWEEP_CONFIG).is_file():
        save_resolved(spec.cfg, out / runs.SWEEP_CONFIG)
    members = members_of(spec.seeds, spec.grid)
    env = make_env(spec.cfg.env)
    folders = member_folders(out, spec, members, env)
    info = runs.read_run_json(out)
    info.update(spec.settings(), members=members)
    attempt = TrainingAttempt(out, spec.cfg, folders, env, stacked=True, log=log, command="sweep", info=info)
    header = (f"exojax {__version__} sweep: {len(members)} members ({len(spec.seeds)} seeds x "
              f"{len(members) // len(spec.seeds)} grid points) of {spec.cfg.name} in one program, "
              f"{jax.device_count()} XLA device(s); folder {out}")
    state = attempt.start(resume=resume, require_checkpoint=require_checkpoint, argv=argv, header=header,
                          restart_hint=f"run the same `exojax sweep` command again with --out {out} to start it "
                                       "over there")
    state, complete = attempt.train(state, stop_after=stop_after, progress=progress)
    return attempt, state, complete
