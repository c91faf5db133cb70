"""The agent learns a brax env it was not written for: MJX inverted_pendulum (brax 0.14.2).

With the default `Config()` (TD3 options, tau 0.005, observation normalisation, 3 x 128
networks, 16 envs x 16 updates) and only the step budget set. A random policy keeps the pole up
~6.5 steps (the episode return is the steps survived, at most 1000). Measured on this machine
(`experiments/brax_recipe.py`, docs/results/learner/brax_recipe*.csv): after 50 k env steps the
deterministic policy balances the pole for all 1000 steps in 5 of 6 seeds, seed 0 among them.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from brax.envs import get_environment

from exojax.agents import ddpg
from exojax.agents.wrappers import wrap_for_training

RECIPE = Path(__file__).resolve().parents[1] / "experiments" / "brax_recipe.py"


def _recipe_script():
    """experiments/brax_recipe.py, whose deterministic evaluation made the committed table."""
    spec = importlib.util.spec_from_file_location("brax_recipe", RECIPE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# Slow (60-150 s on 2 cores): a learning curve, kept out of the default run.
@pytest.mark.slow
def test_default_config_balances_inverted_pendulum_within_50k_env_steps():
    recipe = _recipe_script()
    env = wrap_for_training(get_environment("inverted_pendulum", backend="mjx"), episode_length=recipe.EPISODE)
    res = ddpg.train(env, ddpg.Config(), seed=0, num_env_steps=50_000)
    returns = [r["episode/return"] for r in res.metrics if r["episodes"] > 0]
    assert returns[0] < 20  # the first chunk is mostly uniform random warm-up actions
    steps_up = recipe.deterministic_return(get_environment("inverted_pendulum", backend="mjx"), res.params, res.config,
                                           seed=0)
    assert np.all(steps_up == recipe.EPISODE)
