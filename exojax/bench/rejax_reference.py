"""Times rejax's TD3 on gymnax Pendulum-v1: the reference run beside `exojax bench agent`.

Runs under *another* Python (a virtual environment with rejax installed; rejax is not an
exojax dependency), so it imports nothing from exojax. Prints one JSON line per setting.

    /path/to/rejax-venv/bin/python exojax/bench/rejax_reference.py '[{"envs": 1, "steps": 4096}]'

Each setting is compiled at two run lengths and timed after compile; the rate is
(steps_b - steps_a) / (time_b - time_a), so fixed costs (buffer allocation, the warm-up
fill, the final evaluation) cancel and what is left is the steady training loop.
Settings match the exojax rows: 2 hidden layers of `width` with ReLU, batch 256, one
gradient update per iteration of `envs` env steps (UTD 1 / envs), TD3 policy delay 2.
"""

from __future__ import annotations

import json
import sys
import time


def time_run(envs: int, steps: int, width: int, batch: int) -> tuple[float, float]:
    """(compile seconds, run seconds) of one compiled rejax TD3 training run of `steps` env steps."""
    import flax.linen as nn
    import jax
    import jax.numpy as jnp
    from rejax import TD3
    from rejax.networks import DeterministicPolicy, QNetwork

    algo = TD3.create(
        env="Pendulum-v1", num_envs=envs, num_epochs=1, total_timesteps=steps, eval_freq=steps,
        skip_initial_evaluation=True, fill_buffer=batch, batch_size=batch, buffer_size=100_000,
        learning_rate=1e-3,
    )
    # rejax 0.1.3's TD3.create fixes hidden_layer_sizes=(64, 64); set the networks directly.
    actor = algo.actor
    hidden = (width, width)
    algo = algo.replace(
        actor=DeterministicPolicy(actor.action_dim, actor.action_range, hidden_layer_sizes=hidden,
                                  activation=nn.relu),
        critic=QNetwork(hidden_layer_sizes=hidden, activation=nn.relu),
        eval_callback=lambda algo, ts, rng: jnp.zeros(()),
    )
    t0 = time.perf_counter()
    train = jax.jit(algo.train).lower(jax.random.PRNGKey(0)).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ts, _ = train(jax.random.PRNGKey(1))
    jax.block_until_ready(ts)
    return compile_s, time.perf_counter() - t0


def main(argv: list[str]) -> int:
    """Time every setting of the JSON list in argv[1]."""
    import jax
    import rejax

    for s in json.loads(argv[1]):
        envs, steps = int(s["envs"]), int(s["steps"])
        width, batch = int(s.get("width", 256)), int(s.get("batch", 256))
        c_a, t_a = time_run(envs, steps, width, batch)
        c_b, t_b = time_run(envs, 2 * steps, width, batch)
        rate = steps / max(t_b - t_a, 1e-9)
        print(json.dumps({"library": f"rejax {rejax.__version__ if hasattr(rejax, '__version__') else ''}".strip(),
                          "jax": jax.__version__, "envs": envs, "width": width, "batch": batch,
                          "env_steps_per_s": rate, "updates_per_s": rate / envs,
                          "compile_s": (c_a + c_b) / 2}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
