"""Policy export of a run: params from a train state or a checkpoint -> `policy/` (actor.npz + manifest.json).

The manifest carries what a user of the policy needs besides the network: the observation
layout, action names (exo_<joint>_<side>), the torque limit (action +1 = +limit N m), the
env config, and which checkpoint / experiment it came from. Nothing time-dependent goes in,
so exporting the same checkpoint twice gives identical files (`exojax.policy_write.same`
tells a stale or foreign export from an up-to-date one). The files are written by
`exojax.policy_write`, beside their reader `exojax.policy`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from exojax import policy_write
from exojax.config import ConfigError, to_dict
from exojax.experiment import ExperimentConfig, action_expos, action_names, action_scales


def _manifest_expo(env_cfg: Any) -> float | list[float]:
    """drive.action_expo: one number when every joint shares it, else one per action."""
    expo = action_expos(env_cfg)
    return expo[0] if len(set(expo)) == 1 else expo


def manifest_extra(cfg: ExperimentConfig, env: Any, *, step: int, env_steps: int,
                   selected: dict[str, Any] | None = None) -> dict[str, Any]:
    """The env-side manifest fields of a run's policy (contract: observation_layout, action_names, ...).

    selected: how a `train.export = "best"` policy was chosen (export, val_mae_mean_deg), added to
    the manifest's `checkpoint` entry.
    """
    from exojax.sim.wrappers import residual_prior

    extra = {"prior": residual_prior(env, cfg.env.residual)} if cfg.env.residual.enabled else {}
    e = cfg.env
    if e.drive == "impedance":  # what the exo's driver runs under the policy (absent: torque, held)
        extra["drive"] = {
            "kind": "impedance",
            "law": "tau = clip(kp (q_goal(t) + offset - q) + kd (v_goal(t) - v) + tau_ff, +-torque_limit_nm), "
                   "every physics step; q_goal, v_goal: the scaled desired trajectory at the step's end; "
                   "offset, tau_ff = action scale * ((1 - action_expo) a + action_expo a^3)",
            "action": e.driver.action, "action_expo": _manifest_expo(e),
            "kp": list(np.tile(e.driver.kp, len(e.actuated_sides))),
            "kd": list(np.tile(e.driver.kd, len(e.actuated_sides))), "physics_dt_s": float(e.model.physics_dt),
        }
    return extra | {
        "observation_layout": list(env.observation_layout),
        "action_names": action_names(cfg.env),
        "torque_limit_nm": float(cfg.env.torque_limit),
        "control_dt_s": float(env.dt),
        "env": to_dict(cfg.env),
        "experiment": {"name": cfg.name, "seed": cfg.seed, "config_version": cfg.config_version,
                       "exojax_version": cfg.exojax_version},
        "checkpoint": {"iteration": int(step), "env_steps": int(env_steps), "actor": cfg.train.export_actor,
                       **(selected or {})},
    }


def contents(params: Any, cfg: ExperimentConfig, env: Any, *, step: int, env_steps: int,
             selected: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(manifest, arrays) of one member's unreplicated `ddpg.Params` as the run exports them (the actor
    `train.export_actor` names, the env's manifest fields)."""
    from exojax.agents.ddpg.export import policy_contents

    if cfg.train.export_actor == "target":  # the Polyak-averaged actor is the policy
        params = params.replace(actor=params.target_actor)
    scale, unit = action_scales(cfg.env)
    return policy_contents(params, cfg.agent, action_scale=scale, action_names=action_names(cfg.env), action_unit=unit,
                           manifest_extra=manifest_extra(cfg, env, step=step, env_steps=env_steps, selected=selected))


def export_params(params: Any, cfg: ExperimentConfig, env: Any, folder: str | Path, *, step: int,
                  env_steps: int, selected: dict[str, Any] | None = None) -> Path:
    """Write one member's unreplicated `ddpg.Params` as a policy folder (`contents`)."""
    return policy_write.write(folder, *contents(params, cfg, env, step=step, env_steps=env_steps, selected=selected))


def policy_of(params: Any, cfg: ExperimentConfig, env: Any, *, step: int, env_steps: int) -> Any:
    """The policy `export_params` would write, in memory: an `exojax.policy.Policy` (no files)."""
    from exojax import policy as np_policy

    return np_policy.Policy(*contents(params, cfg, env, step=step, env_steps=env_steps))


def export_safely(params: Any, cfg: ExperimentConfig, env: Any, folder: str | Path, *, step: int, env_steps: int,
                  force: bool = False, selected: dict[str, Any] | None = None) -> tuple[Path, str]:
    """Export to `folder` without silently replacing a different export there (`exojax.policy_write.write_safely`:
    (folder, "written" | "unchanged" | "replaced"); a differing export without force raises FileExistsError)."""
    manifest, arrays = contents(params, cfg, env, step=step, env_steps=env_steps, selected=selected)
    return policy_write.write_safely(folder, manifest, arrays, force=force)


def restore_template(cfg: ExperimentConfig, env: Any, checkpoint_dir: str | Path, step: int | None = None) -> Any:
    """The shape of a run's train state as its checkpoint holds it (`jax.eval_shape` of `ddpg.init`: nothing runs).

    The checkpoint's own env-shard count sets the leading axis (a sweep member placed on one
    device has 1; a checkpoint that does not record it: its arrays' stored leading axis).
    """
    import jax

    from exojax.agents import ddpg
    from exojax.agents.ddpg.checkpoint import env_shards

    shards = env_shards(checkpoint_dir, step)
    if shards > jax.local_device_count():
        raise ConfigError(f"checkpoint {checkpoint_dir} splits its envs over {shards} devices, this process has "
                          f"{jax.local_device_count()}: run with EXOJAX_HOST_DEVICES={shards} to read it")
    return jax.eval_shape(lambda: ddpg.init(env, cfg.agent, cfg.seed, devices=jax.local_devices()[:shards]))


def restore_params(cfg: ExperimentConfig, env: Any, checkpoint_dir: str | Path, *, step: int | None = None
                   ) -> tuple[Any, int, int]:
    """(params of device 0 as numpy, iteration, env_steps) of a checkpoint (default: the latest), without compiling.

    The restore template is the *shape* of `ddpg.init` (jax.eval_shape: no env program is
    compiled or run), so exporting costs seconds, not an MJX compile.
    """

    from exojax.agents import ddpg

    checkpoint_dir = Path(checkpoint_dir)
    if ddpg.latest_step(checkpoint_dir) is None:
        raise FileNotFoundError(f"no checkpoint in {checkpoint_dir} (was the run trained past its first "
                                "checkpoint?)")
    state, _ = ddpg.restore(checkpoint_dir, restore_template(cfg, env, checkpoint_dir, step), step=step, buffer=False)
    return ddpg.unreplicate(state.params), ddpg.iteration_of(state), ddpg.env_steps_of(state)


def restore_export(cfg: ExperimentConfig, env: Any, checkpoint_dir: str | Path
                   ) -> tuple[Any, int, int, dict[str, Any] | None]:
    """(params, iteration, env_steps, selected) of the policy a run exports from its newest checkpoint.

    train.export = "last": that checkpoint's params (selected None); "best": the best params
    kept in it (`exojax.pipeline.validation`), their iteration and env steps, and how they were
    chosen (the `selected` entry of the manifest).
    """
    from exojax.agents.ddpg.checkpoint import load_extra, load_meta

    params, iteration, env_steps = restore_params(cfg, env, checkpoint_dir)
    if cfg.train.export != "best":
        return params, iteration, env_steps, None
    meta = load_meta(checkpoint_dir, iteration)
    best = meta.get("extra", {}).get("best")
    if best is None:
        raise FileNotFoundError(f"checkpoint {Path(checkpoint_dir) / str(iteration)} holds no best parameters "
                                "(train.export = \"best\"; no validation had run by then)")
    best_params = load_extra(checkpoint_dir, iteration, "best", params)  # same structure as the last params
    return best_params, int(best["iteration"]), int(best["env_steps"]), selection(best)


def selection(best: dict[str, Any]) -> dict[str, Any]:
    """The manifest's `checkpoint` entries of a best export: how it was chosen."""
    return {"export": "best", "val_mae_mean_deg": float(best["val_mae_mean_deg"])}
