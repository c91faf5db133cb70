"""Which `ddpg.Config` learns a small brax MJX task in few env steps: candidates x seeds.

Trains each candidate recipe on brax's MJX `inverted_pendulum` (the return is the number of
steps the pole stays up, at most 1000) for `--env-steps` env steps, then runs the deterministic
policy (the online actor, and the target actor) for one 1000-step episode in each of 16 fresh
envs and records its mean return and the share of envs that balanced for the whole episode.
Writes one CSV row per (candidate, seed).

    python experiments/brax_recipe.py --out docs/results/learner/brax_recipe.csv
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs import get_environment

from exojax import tabular
from exojax.agents import ddpg
from exojax.agents.wrappers import wrap_for_training

EPISODE = 1000
EVAL_ENVS = 16


def candidates() -> dict[str, ddpg.Config]:
    """The recipes compared: the paper's algorithm and TD3's options, each at UTD 1/4 and 1."""
    paper = ddpg.Config.paper(num_envs=16, updates_per_iteration=4)
    td3 = paper.replace(twin_critics=True, target_noise=0.2, policy_delay=2, tau=0.005, normalize_observations=True)
    return {
        "paper_utd0.25": paper,
        "td3_utd0.25": td3,  # TD3's three options and its tau, observation normalisation
        "paper_utd1": paper.replace(updates_per_iteration=16),  # one update per env step: Config.paper()
        "td3_utd1": td3.replace(updates_per_iteration=16),  # Config()
    }


def deterministic_return(env, params: ddpg.Params, config: ddpg.Config, seed: int) -> np.ndarray:
    """Steps survived by the deterministic actor `params.actor` in each of EVAL_ENVS fresh 1000-step episodes."""
    policy = ddpg.make_policy(params, config)

    @jax.jit
    def rollout(keys):
        state = jax.vmap(env.reset)(keys)

        def step(carry, _):
            s, alive = carry
            s = jax.vmap(env.step)(s, policy(s.obs))
            alive = alive * (1.0 - s.done)
            return (s, alive), alive

        _, alive = jax.lax.scan(step, (state, jnp.ones(EVAL_ENVS)), None, length=EPISODE)
        return alive.sum(axis=0)

    keys = jax.random.split(jax.random.key(10_000 + seed), EVAL_ENVS)
    return np.asarray(rollout(keys))


def main() -> None:
    """Train every candidate for every seed and write the CSV."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="CSV file to write (refuses to overwrite)")
    p.add_argument("--env-steps", type=int, default=50_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--only", nargs="*", default=None, help="candidate names to run (default: all)")
    args = p.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; choose another --out (results are never overwritten)")
    train_env = wrap_for_training(get_environment("inverted_pendulum", backend="mjx"), episode_length=EPISODE)
    eval_env = get_environment("inverted_pendulum", backend="mjx")
    rows = []
    for name, cfg in candidates().items():
        if args.only and name not in args.only:
            continue
        for seed in args.seeds:
            t0 = time.perf_counter()
            res = ddpg.train(train_env, cfg, seed=seed, num_env_steps=args.env_steps)
            wall = time.perf_counter() - t0
            ret = deterministic_return(eval_env, res.params, cfg, seed)
            # the target actor (Polyak average of the online one; what the exo experiments export)
            ret_t = deterministic_return(eval_env, res.params.replace(actor=res.params.target_actor), cfg, seed)
            explore = [r["episode/return"] for r in res.metrics if r["episodes"] > 0]
            rows.append({"candidate": name, "seed": seed, "env_steps": res.metrics[-1]["env_steps"],
                         "updates": res.metrics[-1]["updates"], "utd": cfg.utd,
                         "eval_return_mean": float(ret.mean()), "eval_balanced_share": float((ret >= EPISODE).mean()),
                         "target_eval_return_mean": float(ret_t.mean()),
                         "target_eval_balanced_share": float((ret_t >= EPISODE).mean()),
                         "last_train_return": float(explore[-1]) if explore else float("nan"),
                         "wall_s_with_compile": wall,
                         "config": " ".join(f"{f.name}={getattr(cfg, f.name)}" for f in dataclasses.fields(cfg)
                                            if getattr(cfg, f.name) != getattr(ddpg.Config.paper(), f.name))})
            print(f"{name} seed {seed}: eval return {ret.mean():.0f}, target actor {ret_t.mean():.0f}, {wall:.0f} s",
                  flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tabular.write_csv(args.out, rows, list(rows[0]))


if __name__ == "__main__":
    main()
