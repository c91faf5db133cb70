"""`exojax finetune RUN --out DIR`: fine-tune a run's exported policy with gradients through MJX.

The policy of RUN (`RUN/policy/`, observation normalisation included and kept fixed) is
trained further by analytic policy gradients (`exojax.agents.apg`) on RUN's own env and
training distribution, with the constraint solver at one iteration (the only setting MJX can
differentiate in reverse mode). DIR becomes a run folder like any other: `config.toml` (RUN's
config with the resolved `[finetune]` section), `policy/` (same manifest format, numpy loader
and native MuJoCo twin; its manifest's `finetune` entry names the source), `finetune.csv` (one
row per chunk of updates) and `run.json`, so `exojax evaluate DIR` and `exojax export`-style
tools read it unchanged. `--diagnose` instead measures the gradient's health against the
horizon (`diagnose.csv`) for the run's model and the smoother variants a user may choose.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from exojax.config import ConfigError

HELP = "fine-tune a run's policy by gradients through the simulator (or --diagnose the gradients)"
COLUMNS = ("updates", "loss", "grad_norm", "grad_norm_max", "skipped", "mae_mean_deg", "wall_s", "updates_per_s")
DIAGNOSE_COLUMNS = ("setting", "horizon", "envs", "nan_share", "norm_median", "norm_max", "snr", "loss")
# The model variants --diagnose compares with the run's own: what each changes (env.model keys).
VARIANTS: dict[str, dict[str, Any]] = {
    "run": {},
    "no_muscles": {"muscles": False},
    "soft_contacts": {"contact_solref": (0.04, 1.0)},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """RUN --out DIR [--set finetune.KEY=VALUE ...] [--diagnose] [--evaluate]."""
    parser.add_argument("run_dir", type=Path, help="trained run folder (config.toml, policy/)")
    parser.add_argument("--out", type=Path, required=True, help="new folder for the fine-tuned run (must not exist "
                                                                "or be empty)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a finetune.* value, e.g. --set finetune.horizon=8 (repeatable)")
    parser.add_argument("--diagnose", action="store_true",
                        help="measure gradient health against the horizon (diagnose.csv) instead of fine-tuning")
    parser.add_argument("--horizons", default="1,2,4,8,16,32",
                        help="--diagnose: horizons in control steps (comma-separated)")
    parser.add_argument("--evaluate", action="store_true",
                        help="after fine-tuning, evaluate the new policy on the config's eval.stages")
    parser.add_argument("--progress", choices=["lines", "none"], default="lines", help="progress lines on stderr")


def load_config(run_dir: Path, overrides: list[str]) -> Any:
    """RUN's resolved config with `finetune.*` overrides (any other key is refused: the policy was trained on
    RUN's env)."""
    from exojax.experiment import load_experiment

    config = run_dir / "config.toml"
    if not config.is_file():
        raise FileNotFoundError(f"{config} does not exist: {run_dir} is not a run folder")
    if not (run_dir / "policy" / "manifest.json").is_file():
        raise FileNotFoundError(f"{run_dir / 'policy' / 'manifest.json'} does not exist: export the run first "
                                "(exojax export)")
    for o in overrides:
        if not o.startswith("finetune."):
            raise ConfigError(f"--set {o}: only finetune.* keys can change (the policy was trained on {config}'s env)")
    return load_experiment(config, overrides)


def claim_out(out: Path, run_dir: Path) -> None:
    """Refuse an `out` that holds anything (nothing is ever overwritten) or that is the source run; make it."""
    if out.resolve() == run_dir.resolve():
        raise ConfigError(f"--out {out}: is the source run; fine-tune into a new folder")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} already exists and is not empty; refusing to overwrite it (choose another --out)")
    out.mkdir(parents=True, exist_ok=True)


def differentiable_env(env_cfg: Any, **model_changes: Any) -> Any:
    """The exo env of `env_cfg` with a one-iteration constraint solver (and `model_changes`)."""
    from exojax.sim.env import ExoGaitEnv

    model = dataclasses.replace(env_cfg.model, iterations=1, **model_changes)
    return ExoGaitEnv(dataclasses.replace(env_cfg, model=model))


def finetune_env(env_cfg: Any, forward: str) -> Any:
    """The env the fine-tune steps: the run's model with one-iteration derivatives ("run"), or the
    one-iteration model alone ("differentiable")."""
    from exojax.agents.apg import SurrogateGradient
    from exojax.sim.env import ExoGaitEnv

    diff = differentiable_env(env_cfg)
    return SurrogateGradient(diff, ExoGaitEnv(env_cfg)) if forward == "run" else diff


def tracked_weights(env: Any) -> np.ndarray:
    """The reward's joint weights per tracked joint (hip, knee, ankle tiled over the actuated sides)."""
    return np.tile(env.config.joint_weights, len(env.config.actuated_sides))


def loss_fn_of(env: Any, kind: str):
    """Per-step objectives of the exo env: each tracked joint's weighted absolute error in degrees ("mae"; they sum
    to the weighted mean) or minus the reward."""
    import jax.numpy as jnp

    names = [f"abs_err_{n}_deg" for n in env.tracked_names]
    w = jnp.asarray(tracked_weights(env), jnp.float32)

    def loss_fn(state):
        err = jnp.stack([state.metrics[n] for n in names])
        loss = w * err / jnp.sum(w) if kind == "mae" else -state.reward
        return loss, {"mae_mean_deg": err.mean()}

    return loss_fn


def critic_value(critic_params: Any, normalizer: Any, agent: Any, env: Any, kind: str, horizon: int, apply_fn: Any):
    """SHAC's tail from a DDPG critic: value(actor params, end state) = the loss expected after the horizon,
    -gamma^H min_i Q_i(s_H, mu(s_H)) in the loss's units.

    The critic estimates the discounted sum of rewards, r = -w_tracking sum_j w_j |e_j| (rad) inside
    the band, so with the "mae" loss (sum_j w_j |e_j| in degrees over sum_j w_j per step) the
    value is scaled by (180 / pi) / (w_tracking sum_j w_j); with "reward" it is -Q as it is.
    `critic_params` are stacked (twin critics: the min, as TD3's targets); `normalizer` the run's
    observation statistics (None: raw observations), `agent` the run's `ddpg.Config`.
    """
    import jax.numpy as jnp

    from exojax.agents.ddpg import networks
    from exojax.agents.ddpg.normalizer import normalize

    if agent.critic_type != "mse":
        raise ConfigError(f"finetune.value_weight: the run's critic is {agent.critic_type!r}; the value at the "
                          "horizon's end needs a scalar critic (agent.critic_type = 'mse')")
    critic = networks.Critic(hidden=tuple(agent.critic_hidden), layer_norm=agent.layer_norm)
    scale = 1.0 if kind == "reward" else float(np.rad2deg(1.0) / (env.config.w_tracking * tracked_weights(env).sum()))
    factor = -(agent.gamma ** horizon) * scale

    def value(actor_params: Any, state: Any) -> Any:
        obs = state.obs[None]
        q = networks.apply_critics(critic, critic_params, normalize(normalizer, obs, agent.obs_clip),
                                   apply_fn(actor_params, state.obs)[None])
        return factor * jnp.min(q, axis=0)[0]

    return value


def run_critic_value(run_dir: Path, cfg: Any, env: Any, apply_fn: Any):
    """`critic_value` of RUN's newest checkpoint: its target critics and observation statistics."""
    from exojax.pipeline import runs
    from exojax.pipeline.policy_io import restore_params

    ckpt = run_dir / runs.CHECKPOINTS
    if not ckpt.is_dir():
        raise FileNotFoundError(f"{ckpt} does not exist: finetune.value_weight > 0 needs the run's checkpoints "
                                "(its DDPG critic)")
    params, _, _ = restore_params(cfg, env, ckpt)
    normalizer = params.normalizer if cfg.agent.normalize_observations else None
    return critic_value(params.target_critic, normalizer, cfg.agent, env, cfg.finetune.loss, cfg.finetune.horizon,
                        apply_fn)


def trainable(params: dict) -> tuple[Any, Any]:
    """(trainable layers, apply_fn(layers, obs)) of an exported policy's jnp params; the normalisation and any
    prior stay as exported."""
    from exojax.eval.controllers import actor_forward

    if "members" in params:
        raise ConfigError("an ensemble policy cannot be fine-tuned; fine-tune each member's run")
    fixed = {k: v for k, v in params.items() if k not in ("layers", "norms")}
    train = {"layers": params["layers"], **({"norms": params["norms"]} if "norms" in params else {})}
    return train, lambda p, obs: actor_forward(fixed | p, obs)


def _policy_arrays(src: Path, layers: Any) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(src / "actor.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for i, (kernel, bias) in enumerate(layers["layers"]):
        arrays[f"layer_{i}_kernel"] = np.asarray(kernel, np.float32)
        arrays[f"layer_{i}_bias"] = np.asarray(bias, np.float32)
    for i, (scale, bias) in enumerate(layers.get("norms", [])):
        arrays[f"layer_{i}_ln_scale"] = np.asarray(scale, np.float32)
        arrays[f"layer_{i}_ln_bias"] = np.asarray(bias, np.float32)
    return json.loads((src / "manifest.json").read_text()), arrays


def finetune_run(run_dir: Path, out: Path, overrides: list[str], *, progress: bool = True) -> dict[str, Any]:
    """Fine-tune RUN's policy into the new run folder `out`; returns its run.json."""
    import jax

    from exojax import __version__, policy_write
    from exojax.agents import apg
    from exojax.agents.ddpg import run_chunks, unreplicate
    from exojax.eval import controllers as C
    from exojax.experiment import save_resolved
    from exojax.pipeline import runs

    cfg = load_config(run_dir, overrides)
    ft = cfg.finetune
    env = finetune_env(cfg.env, ft.forward)
    exo = env.forward if ft.forward == "run" else env
    ctrl = C.policy(exo, run_dir / "policy")
    params, apply_fn = trainable(ctrl.params)
    loss_fn = loss_fn_of(exo, ft.loss)
    value_fn = run_critic_value(run_dir, cfg, exo, apply_fn) if ft.value_weight > 0 else None
    claim_out(out, run_dir)
    save_resolved(cfg, out / runs.CONFIG)
    t0 = time.perf_counter()
    state = apg.init(env, apply_fn, params, ft, seed=cfg.seed, spread_steps=exo.max_episode_length())
    jax.block_until_ready(state)
    init_s = time.perf_counter() - t0
    chunks: dict[int, Any] = {}

    def chunk(n: int):
        if n not in chunks:
            chunks[n] = apg.make_chunk(env, apply_fn, loss_fn, ft, n, value_fn=value_fn)
        return chunks[n]

    rows, counts = [], []
    loop = run_chunks(chunk, state, total_iters=ft.num_updates, chunk_iters=ft.chunk_updates)
    for row, tick in loop:
        row = {k: float(v) for k, v in row.items()} | {"updates": tick.done_iters, "wall_s": tick.wall_s,
                                                       "updates_per_s": tick.iterations / tick.wall_s}
        rows.append(row)
        counts.append(tick.iterations)
        runs.append_csv(out / "finetune.csv", row, COLUMNS + tuple(sorted(k for k in row if k.startswith("weight_"))))
        if progress:
            print(f"finetune: updates {tick.done_iters:>5d}/{ft.num_updates}  loss {row['loss']:.4f}  "
                  f"grad norm {row['grad_norm']:.3g}  skipped {int(row['skipped'])}  "
                  f"{row['updates_per_s']:.2f} updates/s  ETA {tick.eta_s:,.0f} s", file=sys.stderr)
    final = unreplicate(loop.state.params)
    manifest, arrays = _policy_arrays(run_dir / "policy", final)
    manifest["finetune"] = {"source": str(run_dir), "config": dataclasses.asdict(ft), "updates": ft.num_updates,
                            "gradient_solver_iterations": 1}
    policy_write.write_safely(out / runs.POLICY, manifest, arrays)
    # the first chunk's time is mostly its compile: the rate comes from the chunks after it
    k = 1 if len(rows) > 1 else 0
    per_update = sum(r["wall_s"] for r in rows[k:]) / sum(counts[k:])
    info = {
        "status": "complete", "source_run": str(run_dir), "exojax_version": __version__, "devices": jax.device_count(),
        "updates": ft.num_updates, "init_s": init_s, "first_chunk_s": rows[0]["wall_s"],
        "train_s": sum(r["wall_s"] for r in rows), "updates_per_s": 1.0 / per_update,
        "physics_steps_per_s": ft.num_envs * ft.horizon * exo.n_substeps / per_update,
        "skipped_updates": int(sum(r["skipped"] for r in rows)),
    }
    runs.write_run_json(out, info)
    return info


def diagnose_run(run_dir: Path, out: Path, overrides: list[str], horizons: tuple[int, ...], *,
                 progress: bool = True) -> list[dict[str, Any]]:
    """Gradient health of RUN's policy against the horizon for each of VARIANTS (`out`/diagnose.csv)."""
    import jax

    from exojax.agents import apg
    from exojax.eval import controllers as C
    from exojax.pipeline import runs

    cfg = load_config(run_dir, overrides)
    ft = cfg.finetune
    claim_out(out, run_dir)
    rows = []
    for name, changes in VARIANTS.items():
        env = differentiable_env(cfg.env, **changes)
        params, apply_fn = trainable(C.policy(env, run_dir / "policy").params)
        loss_fn = loss_fn_of(env, ft.loss)
        state = apg.init(env, apply_fn, params, ft, seed=cfg.seed, spread_steps=env.max_episode_length(),
                         devices=jax.local_devices()[:1])
        starts = jax.tree_util.tree_map(lambda x: x[0], state.env_state)
        t0 = time.perf_counter()
        stats_fn = functools.partial(apg.gradient_stats, env, apply_fn, loss_fn, horizons=horizons, remat=ft.remat)
        stats = jax.device_get(jax.jit(stats_fn)(params, starts))
        for i, h in enumerate(horizons):
            row = {"setting": name, "horizon": h, "envs": ft.num_envs, **{k: float(v[i]) for k, v in stats.items()}}
            rows.append(row)
            runs.append_csv(out / "diagnose.csv", row, DIAGNOSE_COLUMNS)
            if progress:
                print(f"diagnose: {name:14s} H {h:3d}  NaN {row['nan_share']:.2f}  |g| median {row['norm_median']:.3g}"
                      f"  max {row['norm_max']:.3g}  SNR {row['snr']:.3g}  loss {row['loss']:.3f}", file=sys.stderr)
        if progress:
            print(f"diagnose: {name} took {time.perf_counter() - t0:.0f} s (compile included)", file=sys.stderr)
    return rows


def parse_horizons(text: str) -> tuple[int, ...]:
    """'1,2,4' -> (1, 2, 4); each >= 1."""
    try:
        hs = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--horizons {text!r}: must be comma-separated integers") from None
    if not hs or any(h < 1 for h in hs):
        raise ConfigError(f"--horizons {text!r}: each horizon must be >= 1")
    return hs


def run(args: argparse.Namespace) -> int:
    """Fine-tune (or diagnose), then optionally evaluate."""
    progress = args.progress == "lines"
    horizons = parse_horizons(args.horizons)
    new = not args.out.exists()
    try:
        if args.diagnose:
            diagnose_run(args.run_dir, args.out, list(args.set), horizons, progress=progress)
            print(f"gradient diagnostic: {args.out / 'diagnose.csv'}")
            return 0
        info = finetune_run(args.run_dir, args.out, list(args.set), progress=progress)
    except BaseException:
        if new and args.out.is_dir():  # a folder this command made holds nothing a user wrote
            shutil.rmtree(args.out)
        raise
    print(f"fine-tuned run folder: {args.out}  ({info['updates']} updates, {info['train_s']:.0f} s, "
          f"{info['skipped_updates']} skipped)")
    if args.evaluate:
        from exojax.eval.run import evaluate_run, format_summary
        from exojax.experiment import load_experiment

        cfg = load_experiment(args.out / "config.toml")
        print(format_summary(evaluate_run(args.out, stages=tuple(cfg.eval.stages))))
    return 0
