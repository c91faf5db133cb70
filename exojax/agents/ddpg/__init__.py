"""Pure-JAX DDPG (and TD3 options) for any brax `Env`, fused into one compiled program.

Public API:
- `Config`: all hyperparameters (`Config()` our recipe, `Config.paper()` the paper's; see config.py).
- `init(env, config, seed, *, devices=None) -> TrainState` (leading axis = local devices).
- `make_train_chunk(env, config, iterations, *, devices=None) -> TrainChunk`, a compiled
  `chunk(state) -> (state, metrics)` (input state donated).
- `train(env, config, *, seed, num_env_steps, progress_fn=None, checkpoint_dir=None, ...)
  -> TrainResult` (params, metrics rows, final state, network spec).
- `make_policy(result) -> policy(obs)` deterministic, obs single or batched.
- `save` / `restore` / `latest_step` (orbax checkpoints of the whole TrainState).
- `export_policy(params, config, folder, *, manifest_extra=None, ...)` -> actor.npz + manifest.json
  (load with numpy only: `exojax.policy.load`).
- `sweep(env, config, *, seeds, num_env_steps, hparams=None)`: many members as one vmapped program.
- `run_chunks(chunk, state, *, total_iters, chunk_iters, ...)`: the host loop every training
  path runs (iterate it: host metrics and a `Tick` after each compiled chunk; `.state` after it).

Envs: a single (unbatched) brax Env; the trainer vmaps it and puts
`exojax.agents.wrappers.AutoResetWrapper` on top if it is missing. Time-limit truncation
(`info["truncation"]`) bootstraps, termination does not.

Devices: the chunk is one SPMD program (`jax.jit` of `jax.shard_map`, `exojax.parallel`)
over a mesh of every device (under `jax.distributed` every process's: call
`exojax.parallel.join` first and run the same program on each host). num_envs, batch_size
and buffer_size split evenly over the env shards; gradients are pmean-ed so params stay
identical. A sweep places its members on devices where the device count divides them.
"""

from exojax.agents.ddpg.checkpoint import latest_step, restore, save
from exojax.agents.ddpg.config import SWEEPABLE, Config
from exojax.agents.ddpg.export import export_policy
from exojax.agents.ddpg.loop import ChunkLoop, Tick, env_steps_of, host_metrics, iteration_of, run_chunks
from exojax.agents.ddpg.state import Params, TrainState, init, unreplicate
from exojax.agents.ddpg.sweep import SweepResult, init_sweep, make_sweep_chunk, sweep
from exojax.agents.ddpg.train import TrainChunk, TrainResult, make_policy, make_train_chunk, train

__all__ = [
    "Config", "SWEEPABLE", "Params", "TrainState", "TrainChunk", "TrainResult", "SweepResult", "init",
    "make_train_chunk", "train", "make_policy", "host_metrics", "unreplicate", "save", "restore", "latest_step",
    "export_policy", "sweep", "init_sweep", "make_sweep_chunk", "run_chunks", "ChunkLoop", "Tick",
    "iteration_of", "env_steps_of",
]
