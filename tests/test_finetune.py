"""`exojax finetune`: a fine-tuned run folder from a run's exported policy, on the real exo env.

The source run is a small policy written straight into a run folder (fixed pelvis, one 10 ms
physics step per control step). Checked: the folder's files, the policy's manifest and numpy
loader against the JAX actor, refusals that lose nothing. The end-to-end fine-tune compiles a
gradient through the MJX step (about a minute on 2 cores): those tests are marked slow; the
export round trip and the refusals run by default.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import policy as np_policy
from exojax import policy_write
from exojax.config import ConfigError
from exojax.eval.controllers import actor_forward, policy_params
from exojax.experiment import ExperimentConfig, action_names, action_scales, experiment_from_dict, save_resolved
from exojax.pipeline import finetune as F
from exojax.pipeline.policy_io import manifest_extra
from exojax.sim.env import ExoGaitEnv

ENV = {"reset_noise_deg": 0.0, "model": {"pelvis": "fixed", "physics_dt": 0.01}, "user": {"update_dt": 0.01}}
FINETUNE = {"horizon": 3, "num_envs": 2, "num_updates": 2, "chunk_updates": 1, "learning_rate": 1e-3}


@pytest.fixture(scope="module")
def source_run(tmp_path_factory) -> Path:
    """A run folder holding config.toml and a random small actor exported as its policy/."""
    run = tmp_path_factory.mktemp("source")
    cfg = experiment_from_dict({"config_version": 1, "name": "small", "env": ENV, "finetune": FINETUNE})
    env = ExoGaitEnv(cfg.env)
    rng = np.random.default_rng(0)
    sizes = [env.observation_size, 8, 8, env.action_size]
    layers = [(rng.normal(0, 0.3, (a, b)), rng.normal(0, 0.1, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    scale, unit = action_scales(cfg.env)
    manifest, arrays = policy_write.contents(
        layers, obs_mean=np.zeros(env.observation_size), obs_std=np.ones(env.observation_size), normalize=False,
        obs_clip=10.0, action_scale=scale, action_names=action_names(cfg.env), action_unit=unit,
        extra=manifest_extra(cfg, env, step=0, env_steps=0))
    policy_write.write(run / "policy", manifest, arrays)
    save_resolved(cfg, run / "config.toml")
    return run


@pytest.fixture(scope="module")
def tuned(source_run, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("tuned") / "run"
    return out, F.finetune_run(source_run, out, [], progress=False)


def test_changed_layers_export_with_the_source_manifest_and_load_as_the_jax_actor(source_run):
    params, pol = policy_params(source_run / "policy")
    layers, apply_fn = F.trainable(params)
    moved = jax.tree_util.tree_map(lambda x: x + 0.01, layers)
    manifest, arrays = F._policy_arrays(source_run / "policy", moved)
    new = np_policy.Policy(manifest, arrays)
    obs = np.random.default_rng(2).normal(size=(4, pol.obs_size)).astype(np.float32)
    np.testing.assert_allclose(new(obs), np.asarray(apply_fn(moved, jnp.asarray(obs))), atol=1e-5)
    assert not np.allclose(new(obs), pol(obs))
    np.testing.assert_array_equal(arrays["obs_mean"], pol.obs_mean.astype(np.float32))


@pytest.mark.slow
def test_the_fine_tuned_folder_is_a_run_folder_with_a_changed_policy(source_run, tuned):
    out, info = tuned
    assert sorted(p.name for p in out.iterdir()) == ["config.toml", "finetune.csv", "policy", "run.json"]
    assert info["status"] == "complete" and info["skipped_updates"] == 0 and info["updates"] == 2
    assert json.loads((out / "run.json").read_text())["source_run"] == str(source_run)
    rows = (out / "finetune.csv").read_text().splitlines()
    assert rows[0].split(",") == list(F.COLUMNS) and len(rows) == 3
    src, new = np_policy.load(source_run / "policy"), np_policy.load(out / "policy")
    assert new.manifest["finetune"]["source"] == str(source_run)
    assert new.manifest["observation_layout"] == src.manifest["observation_layout"]
    moved = [np.abs(a - b).max() for (a, _), (b, _) in zip(src.layers, new.layers)]
    # Adam's steps are about the learning rate per weight and update: 2 updates move each by <= ~2e-3
    assert all(0 < m <= 2.5e-3 for m in moved)
    np.testing.assert_array_equal(new.obs_mean, src.obs_mean)


@pytest.mark.slow
def test_the_numpy_loader_reproduces_the_fine_tuned_jax_actor(tuned):
    out, _ = tuned
    params, pol = policy_params(out / "policy")
    obs = np.random.default_rng(1).normal(size=(5, pol.obs_size)).astype(np.float32)
    np.testing.assert_allclose(pol(obs), np.asarray(jax.jit(actor_forward)(params, jnp.asarray(obs))), atol=1e-5)


def test_refusals_name_the_folder_or_key_and_keep_what_is_there(source_run, tmp_path):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        F.claim_out(out, source_run)
    assert (out / "notes.txt").read_text() == "mine" and len(list(out.iterdir())) == 1
    with pytest.raises(ConfigError, match="--set env.torque_limit=100: only finetune"):
        F.load_config(source_run, ["env.torque_limit=100"])
    with pytest.raises(ConfigError, match="is the source run"):
        F.claim_out(source_run, source_run)
    with pytest.raises(FileNotFoundError, match="is not a run folder"):
        F.load_config(tmp_path, [])
    with pytest.raises(ConfigError, match="--horizons"):
        F.parse_horizons("4,x")


def test_the_finetune_section_round_trips_through_the_resolved_config(source_run):
    cfg = F.load_config(source_run, ["finetune.horizon=5"])
    assert cfg.finetune.horizon == 5 and cfg.finetune.num_envs == FINETUNE["num_envs"]
    assert ExperimentConfig().finetune.horizon == 16


def test_the_critic_value_is_minus_the_discounted_min_q_in_the_losss_degrees():
    from types import SimpleNamespace

    from exojax.agents import ddpg
    from exojax.agents.ddpg import networks

    agent = ddpg.Config(critic_hidden=(8,), gamma=0.9)
    critic = networks.Critic(hidden=(8,))
    params = networks.init_critics(critic, jax.random.PRNGKey(0), 2, 3, 2)
    params = jax.tree_util.tree_map(lambda x: x * 50.0, params)  # away from the near-zero output init
    env = SimpleNamespace(config=SimpleNamespace(joint_weights=(1.0, 1.0, 2.0), actuated_sides=("r",),
                                                 w_tracking=5.0))
    actor = lambda w, obs: jnp.tanh(w * obs[:2])  # noqa: E731
    state = SimpleNamespace(obs=jnp.asarray([0.3, -0.2, 0.5], jnp.float32))
    w = jnp.asarray(0.7, jnp.float32)
    a = actor(w, state.obs)
    q = min(float(critic.apply(jax.tree_util.tree_map(lambda p, i=i: p[i], params), state.obs[None], a[None])[0])
            for i in range(2))
    mae = F.critic_value(params, None, agent, env, "mae", 4, actor)(w, state)
    reward = F.critic_value(params, None, agent, env, "reward", 4, actor)(w, state)
    np.testing.assert_allclose(float(reward), -(0.9 ** 4) * q, rtol=1e-5)
    np.testing.assert_allclose(float(mae), -(0.9 ** 4) * q * (180 / np.pi) / (5.0 * 4.0), rtol=1e-5)
    with pytest.raises(ConfigError, match="needs a scalar critic"):
        F.critic_value(params, None, ddpg.Config(critic_type="c51"), env, "mae", 4, actor)
