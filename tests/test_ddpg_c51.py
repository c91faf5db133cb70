"""The C51 critic (critic_type = "c51"): projection by hand, loss minimum, done / time-limit / n-step
targets, twin selection, config and TOML, bitwise reproducibility and resume, sweeps, export,
and learned values on the probe envs."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg_helpers import check_reproducible_and_resumes, leaves_equal
from exojax import policy as policy_lib
from exojax.agents import ddpg
from exojax.agents.ddpg import distributional as dist
from exojax.agents.ddpg import networks
from exojax.agents.ddpg.loop import TIMING_KEYS
from exojax.agents.ddpg.state import modules
from exojax.agents.probes import ProbeEnv
from exojax.config import ConfigError, from_dict, to_dict

Z5 = dist.support(5, -2.0, 2.0)  # atoms -2 -1 0 1 2, dz = 1
BASE = ddpg.Config.paper(actor_hidden=(16, 16), critic_hidden=(16, 16), num_envs=4, updates_per_iteration=2,
                         batch_size=16, buffer_size=64, warmup_steps=8,
                         critic_type="c51", num_atoms=11, v_min=-1.0, v_max=9.0)
# Every learner option at once, with the C51 critic.
ALL = BASE.replace(twin_critics=True, target_noise=0.2, policy_delay=2, exploration="ou", normalize_observations=True,
                   n_step=3, layer_norm=True, noise_sigma_range=(0.05, 0.6), weight_decay=0.01,
                   lr_schedule="cosine", lr_floor=0.2, noise_schedule="linear", schedule_env_steps=160)


def _project(probs, reward, discount):
    f = lambda *a: np.asarray(dist.project(*(jnp.asarray(x, jnp.float32) for x in a), Z5))  # noqa: E731
    return f(probs, reward, discount)


def _constant_critic(logits: np.ndarray, n: int, obs_size: int = 1, action_size: int = 1):
    """Params of `n` stacked C51 critics whose logits are `logits[k]` for every input (out kernel 0)."""
    critic = networks.Critic((8,), atoms=logits.shape[-1])
    params = networks.init_critics(critic, jax.random.PRNGKey(0), n, obs_size, action_size)
    out = params["params"]["out"]
    out = {"kernel": jnp.zeros_like(out["kernel"]), "bias": jnp.asarray(logits, jnp.float32).reshape(n, -1)}
    return critic, {"params": {**params["params"], "out": out}}


# ---- the projection ----

def test_projection_hand_computed():
    """Support -2..2 (dz 1); rows: (next distribution, reward, discount) -> projected target."""
    rows = [
        ([0, 0, 1, 0, 0], 0.5, 1.0, [0, 0, 0.5, 0.5, 0]),  # lands between atoms 0 and 1
        ([0.2] * 5, 0.0, 0.5, [0, 0.3, 0.4, 0.3, 0]),  # -1, -0.5, 0, 0.5, 1
        ([0.5, 0, 0, 0.5, 0], 1.5, 1.0, [0, 0.25, 0.25, 0, 0.5]),  # -2 -> -0.5; 1 -> 2.5, clipped to the end atom
        ([0.1, 0.2, 0.3, 0.4, 0], -7.0, 1.0, [1, 0, 0, 0, 0]),  # all below the support: the first atom
        ([0.1, 0.2, 0.3, 0.4, 0], 30.0, 0.9, [0, 0, 0, 0, 1]),  # all above: the last atom
        ([0.1, 0.2, 0.3, 0.4, 0], 0.3, 0.0, [0, 0, 0.7, 0.3, 0]),  # done: all mass at the reward, 0.3
        ([0.1, 0.2, 0.3, 0.4, 0], 1.0, 0.0, [0, 0, 0, 1, 0]),  # done, reward on an atom
    ]
    probs, reward, discount, want = (np.array([r[i] for r in rows], np.float32) for i in range(4))
    got = _project(probs, reward, discount)
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-6)
    # the projection keeps the mean of the clipped moved atoms (what lower_twin compares)
    moved = np.clip(reward[:, None] + discount[:, None] * np.asarray(Z5), -2, 2)
    np.testing.assert_allclose(got @ np.asarray(Z5), np.sum(probs * moved, axis=1), atol=1e-6)


def test_projection_of_random_rows_is_a_distribution_with_the_clipped_mean():
    rng = np.random.default_rng(0)
    z = dist.support(51, -10.0, 10.0)
    probs = jax.nn.softmax(jnp.asarray(rng.normal(size=(64, 51)), jnp.float32) * 3)
    reward = jnp.asarray(rng.uniform(-12, 12, 64), jnp.float32)
    discount = jnp.asarray(rng.choice([0.0, 0.5, 0.97, 1.0], 64), jnp.float32)
    got = np.asarray(dist.project(probs, reward, discount, z))
    assert got.min() >= 0.0
    np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-5)
    moved = np.clip(np.asarray(reward)[:, None] + np.asarray(discount)[:, None] * np.asarray(z), -10, 10)
    np.testing.assert_allclose(got @ np.asarray(z), np.sum(np.asarray(probs) * moved, axis=1), atol=1e-4)


def test_lower_twin_chooses_per_row():
    """r = 1, discount 1. Row 0: twin 0 has the lower expected target; row 1: twin 1. Row 2: the raw
    means (1 vs 1.25) favour twin 0, the clipped targets (2 vs 1.5) twin 1: the target's value decides."""
    a = np.array([[0, 0, 1, 0, 0], [0, 0, 0, 0, 1], [0, 0, 0, 1, 0]], np.float32)
    b = np.array([[0, 0, 0, 0, 1], [1, 0, 0, 0, 0], [0, 0.25, 0, 0, 0.75]], np.float32)
    probs = jnp.asarray(np.stack([a, b]))
    got = np.asarray(dist.lower_twin(probs, jnp.ones(3), jnp.ones(3), Z5))
    np.testing.assert_array_equal(got, np.stack([a[0], b[1], b[2]]))
    np.testing.assert_array_equal(np.asarray(dist.lower_twin(probs[:1], jnp.ones(3), jnp.ones(3), Z5)), a)


# ---- the loss ----

def test_cross_entropy_is_minimal_with_zero_gradient_at_the_target():
    target = jax.nn.softmax(jax.random.normal(jax.random.PRNGKey(0), (8, 5)))
    logits = jnp.log(target)
    loss = lambda lg: jnp.sum(dist.cross_entropy(lg, target))  # noqa: E731
    np.testing.assert_allclose(np.asarray(jax.grad(loss)(logits)), 0.0, atol=1e-6)
    entropy = -jnp.sum(target * jnp.log(target))
    np.testing.assert_allclose(float(loss(logits)), float(entropy), rtol=1e-5)
    for seed in range(3):
        bumped = logits + 0.1 * jax.random.normal(jax.random.PRNGKey(seed + 1), logits.shape)
        assert float(loss(bumped)) > float(loss(logits))


def test_critic_loss_gradient_vanishes_when_the_critic_predicts_its_target():
    """reward 0, gamma 1, no termination: the projected target is the target critic's own distribution
    (the twin with the lower expected value), constant over inputs; an online critic with the same
    logits already predicts it."""
    p0, p1 = np.array([0.1, 0.2, 0.3, 0.25, 0.15]), np.array([0.3, 0.1, 0.2, 0.2, 0.2])  # means 0.15, -0.1
    critic, target = _constant_critic(np.log(np.stack([p0, p1])), 2)
    actor = networks.Actor((8,), 1)
    ap = actor.init(jax.random.PRNGKey(1), jnp.zeros((1, 1)))
    batch = {"obs": jnp.linspace(-1, 1, 6)[:, None], "action": jnp.zeros((6, 1)), "reward": jnp.zeros(6),
             "next_obs": jnp.linspace(1, 2, 6)[:, None], "terminated": jnp.zeros(6)}
    hp = {"gamma": jnp.float32(1.0), "target_noise": jnp.float32(0.2), "target_noise_clip": jnp.float32(0.5)}

    def loss(online):
        return dist.critic_loss(online, ap, target, batch, jax.random.PRNGKey(2), hp, actor=actor, critic=critic,
                                stats=None, obs_clip=10.0, z=Z5)

    grad = jax.jit(jax.value_and_grad(loss, has_aux=True))
    # online = target: twin 1's distribution is the target of both, so only twin 0 is off it
    (_, aux), grads = grad(target)
    assert np.abs(np.asarray(grads["params"]["out"]["bias"][0])).max() > 1e-2
    np.testing.assert_allclose(np.asarray(grads["params"]["out"]["bias"][1]), 0.0, atol=1e-6)
    np.testing.assert_allclose(float(aux["q_mean"]), 0.15, atol=1e-6)  # twin 0's expected value
    # both online twins on the target: every gradient vanishes and the loss is twice its entropy
    _, online = _constant_critic(np.log(np.stack([p1, p1])), 2)
    (value, aux), grads = grad(online)
    for g in jax.tree.leaves(grads):
        np.testing.assert_allclose(np.asarray(g), 0.0, atol=1e-6)
    np.testing.assert_allclose(float(value), 2 * -np.sum(p1 * np.log(p1)), rtol=1e-5)
    np.testing.assert_allclose(float(aux["q_mean"]), -0.1, atol=1e-6)


def test_actor_loss_is_minus_critic_1s_expected_value():
    """Twins with expected values 0.15 and -0.1 everywhere: the actor follows critic 1 (not the minimum)."""
    p0, p1 = np.array([0.1, 0.2, 0.3, 0.25, 0.15]), np.array([0.3, 0.1, 0.2, 0.2, 0.2])
    critic, params = _constant_critic(np.log(np.stack([p0, p1])), 2)
    actor = networks.Actor((8,), 1)
    ap = actor.init(jax.random.PRNGKey(1), jnp.zeros((1, 1)))
    loss = jax.jit(lambda a, c: dist.actor_loss(a, c, {"obs": jnp.linspace(-1, 1, 6)[:, None]}, actor=actor,
                                                critic=critic, stats=None, obs_clip=10.0, z=Z5))
    np.testing.assert_allclose(float(loss(ap, params)), -0.15, atol=1e-6)
    swapped = jax.tree.map(lambda x: x[::-1], params)
    np.testing.assert_allclose(float(loss(ap, swapped)), 0.1, atol=1e-6)


def test_target_termination_time_limit_and_nstep_discount():
    """Row 0 terminated: all mass at r. Row 1 a time limit (truncated, not terminated): bootstraps with
    gamma. Row 2 an n-step row: its own discount gamma^k. Same next distribution p' in every row."""
    p = np.array([0.1, 0.2, 0.3, 0.4, 0.0]) + 1e-12
    critic, params = _constant_critic(np.log(p)[None], 1)
    actor = networks.Actor((8,), 1)
    ap = actor.init(jax.random.PRNGKey(1), jnp.zeros((1, 1)))
    hp = {"gamma": jnp.float32(0.5), "target_noise": jnp.float32(0.0), "target_noise_clip": jnp.float32(0.5)}
    batch = {"obs": jnp.zeros((3, 1)), "action": jnp.zeros((3, 1)), "reward": jnp.full(3, 0.3),
             "next_obs": jnp.ones((3, 1)), "terminated": jnp.array([1.0, 0.0, 0.0]),
             "truncated": jnp.array([0.0, 1.0, 0.0])}
    target = jax.jit(lambda b: dist.target_distribution(ap, params, b, jax.random.PRNGKey(0), hp, actor=actor,
                                                        critic=critic, stats=None, obs_clip=10.0, z=Z5))
    one = np.asarray(target({k: v[:2] for k, v in batch.items()}))
    np.testing.assert_allclose(one[0], [0, 0, 0.7, 0.3, 0], atol=1e-6)
    # 0.3 + 0.5 z = -0.7 -0.2 0.3 0.8 (1.3 has no mass): atom -1 gets 0.1 * 0.7 + 0.2 * 0.2,
    # atom 0 0.1 * 0.3 + 0.2 * 0.8 + 0.3 * 0.7 + 0.4 * 0.2, atom 1 0.3 * 0.3 + 0.4 * 0.8
    np.testing.assert_allclose(one[1], [0, 0.11, 0.48, 0.41, 0], atol=1e-6)
    nstep = {**batch, "discount": jnp.array([0.125, 0.125, 0.25])}
    three = np.asarray(target(nstep))
    np.testing.assert_allclose(three[0], [0, 0, 0.7, 0.3, 0], atol=1e-6)  # terminated: the discount is unused
    np.testing.assert_allclose(three[1], _project(p[None], [0.3], [0.125])[0], atol=1e-6)
    np.testing.assert_allclose(three[2], _project(p[None], [0.3], [0.25])[0], atol=1e-6)


# ---- config, state, TOML ----

def test_defaults_off_and_state_shapes():
    cfg = ddpg.Config()
    assert (cfg.critic_type, cfg.num_atoms, cfg.v_min, cfg.v_max, cfg.distributional) == ("mse", 101, -250.0, 250.0,
                                                                                          False)
    env = ProbeEnv("constant")
    plain = ddpg.init(env, BASE.replace(critic_type="mse"), 0)
    assert plain.params.critic["params"]["out"]["kernel"].shape == (2, 1, 16, 1)  # (devices, critics, in, out)
    c51 = ddpg.init(env, BASE.replace(twin_critics=True), 0)
    assert c51.params.critic["params"]["out"]["kernel"].shape == (2, 2, 16, 11)
    assert c51.params.target_critic["params"]["out"]["bias"].shape == (2, 2, 11)
    # the rest of the state is the same pytree, and the actor the same values
    assert jax.tree.structure(plain) == jax.tree.structure(ddpg.init(env, BASE, 0))
    assert leaves_equal(plain.params.actor, c51.params.actor)


@pytest.mark.parametrize("changes, match", [
    (dict(critic_type="qr"), "critic_type"), (dict(num_atoms=1), "num_atoms"),
    (dict(v_min=1.0, v_max=1.0), "v_min"), (dict(v_min=2.0, v_max=-2.0), "v_min"),
    (dict(v_max=float("inf")), "v_min"),
])
def test_config_validation(changes, match):
    with pytest.raises(ValueError, match=match):
        ddpg.Config(**changes)


@pytest.mark.parametrize("table, key", [
    ({"critic_type": "c52"}, "agent.critic_type"), ({"num_atoms": 1}, "agent.num_atoms"),
    ({"num_atoms": 51.5}, "agent.num_atoms"), ({"v_min": 5, "v_max": 0}, "agent.v_min"),
])
def test_bad_values_name_the_key(table, key):
    with pytest.raises(ConfigError, match=key):
        from_dict(ddpg.Config, table, source="x.toml", prefix="agent")


def test_experiment_toml_and_set_override(tmp_path: Path):
    from exojax.experiment import load_experiment, save_resolved

    path = tmp_path / "exp.toml"
    path.write_text("config_version = 1\nname = 'x'\n[agent]\ncritic_type = 'c51'\nnum_atoms = 51\n"
                    "v_min = -100\nv_max = 0\n")
    a = load_experiment(path).agent
    assert (a.critic_type, a.num_atoms, a.v_min, a.v_max) == ("c51", 51, -100.0, 0.0) and a.distributional
    repo = Path(__file__).resolve().parents[1]
    cfg = load_experiment(repo / "experiments" / "tiny.toml", ["agent.critic_type=c51", "agent.v_max=10"])
    assert cfg.agent.critic_type == "c51" and cfg.agent.v_max == 10.0 and cfg.agent.num_atoms == 101
    assert load_experiment(save_resolved(cfg, tmp_path / "resolved.toml")) == cfg
    with pytest.raises(ConfigError, match="agent.critic_type"):
        load_experiment(path, ["agent.critic_type=quantile"])


def test_checkpoints_without_the_new_fields_still_match_their_agent_config():
    """A checkpoint written before the C51 fields existed holds an agent config without them: they count
    as their defaults, so an unchanged run resumes; a run that turned C51 on does not match it."""
    from exojax.pipeline.training_attempt import agent_config_matches

    agent = ddpg.Config(num_envs=8)
    old = {k: v for k, v in to_dict(agent).items() if k not in ("critic_type", "num_atoms", "v_min", "v_max")}
    assert agent_config_matches(old, agent) and agent_config_matches(to_dict(agent), agent)
    assert not agent_config_matches(old, agent.replace(critic_type="c51"))
    assert not agent_config_matches({**old, "num_envs": 16}, agent)


# ---- training: bitwise reproducibility, resume, sweeps, export ----

def test_every_option_with_c51_reproducible_resumes_and_exports(tmp_path: Path):
    env = ProbeEnv("constant", horizon=5)
    kw = dict(seed=3, iterations_per_chunk=10)  # the half run ends on a chunk boundary: same metrics rows
    full = ddpg.train(env, ALL, num_env_steps=160, **kw)
    again = ddpg.train(env, ALL, num_env_steps=160, **kw)
    assert leaves_equal(full.state, again.state)
    ckpt = tmp_path / "run"
    ddpg.train(env, ALL, num_env_steps=80, checkpoint_dir=ckpt, **kw)
    resumed = ddpg.train(env, ALL, num_env_steps=160, checkpoint_dir=ckpt, **kw)
    assert leaves_equal(full.state, resumed.state)
    rows = lambda r: [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in r.metrics]  # noqa: E731
    assert leaves_equal(rows(full), rows(resumed)) and leaves_equal(rows(full), rows(again))
    assert all(np.isfinite(r["q_mean"]) and np.isfinite(r["critic_loss"]) for r in full.metrics[2:])
    spec = full.network["critic"]
    assert (spec["output"], spec["num_atoms"], spec["v_min"], spec["v_max"]) == ("c51 logits", 11, -1.0, 9.0)
    assert spec["layer_norm"] and "num_atoms" not in full.network["actor"]
    # the actor exports as always: the manifest knows nothing of the critic, the loader runs it
    folder = ddpg.export_policy(full, ALL, tmp_path / "pol")
    pol = policy_lib.load(folder)
    obs = np.random.default_rng(0).uniform(-3, 3, (16, 1)).astype(np.float32)
    np.testing.assert_allclose(pol(obs), np.asarray(ddpg.make_policy(full)(obs)), atol=1e-5)
    assert "critic" not in pol.manifest["network"] and "num_atoms" not in str(pol.manifest)


@pytest.mark.slow  # the default run covers every option with C51: test_every_option_with_c51_...
@pytest.mark.parametrize("changes", [{}, dict(twin_critics=True, target_noise=0.2), dict(n_step=3, layer_norm=True)],
                         ids=["c51", "twin", "nstep_layer_norm"])
def test_c51_reproducible_and_resumes_bitwise(changes, tmp_path: Path):
    """Same seed twice -> identical states; 5 chunks, checkpoint, restore, 5 more == 10 straight."""
    _, meta = check_reproducible_and_resumes(BASE.replace(**changes), tmp_path)
    assert meta["config"]["critic_type"] == "c51"


def test_sweep_with_c51_equals_members_one_by_one():
    cfg = BASE.replace(twin_critics=True, target_noise=0.2)
    env = ProbeEnv("action_reward")
    hp = {"critic_lr": [1e-3, 3e-3], "gamma": [0.9, 0.5]}
    res = ddpg.sweep(env, cfg, seeds=[0, 1], hparams=hp, num_env_steps=80, iterations_per_chunk=10)
    # 2 members on 2 devices: one member per device, so member 1 is its run on one device
    one = ddpg.train(env, cfg.replace(critic_lr=3e-3, gamma=0.5), seed=1, num_env_steps=80, iterations_per_chunk=10,
                     devices=jax.devices()[:1])
    for a, b in zip(jax.tree.leaves(res.member_params(1)), jax.tree.leaves(one.params)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)  # vmapped matmuls: float32 rounding
    for k in ("q_mean", "critic_loss"):
        np.testing.assert_allclose(np.asarray(res.metrics[-1][k])[1], one.metrics[-1][k], rtol=1e-4)
    assert not np.allclose(jax.tree.leaves(res.member_params(0))[0], jax.tree.leaves(res.member_params(1))[0])
    with pytest.raises(ValueError, match="v_min"):
        ddpg.init_sweep(env, cfg, [0, 1], {"v_min": [-1.0, -2.0]})


# ---- learning ----

@pytest.mark.parametrize("kind, twin, expected", [
    ("constant", True, 2.0),
    pytest.param("terminal", False, 1.0, marks=pytest.mark.slow),  # terminations: by hand in test_target_...
])
def test_c51_learns_the_probe_value_and_a_point_mass(kind, twin, expected):
    """gamma 0.5: Q = 1 / (1 - 0.5) = 2 through the time limits of "constant", Q = 1 where every step
    terminates. The return is deterministic, so the learned distribution is a point mass on its atom."""
    cfg = ddpg.Config.paper(actor_hidden=(32, 32), critic_hidden=(32, 32), num_envs=8, updates_per_iteration=8,
                            batch_size=64, buffer_size=2048, warmup_steps=0, gamma=0.5, tau=0.05, twin_critics=twin,
                            critic_type="c51", num_atoms=21, v_min=-1.0, v_max=4.0)  # dz 0.25: 1 and 2 are atoms
    res = ddpg.train(ProbeEnv(kind), cfg, seed=0, num_env_steps=8 * 200, iterations_per_chunk=100)
    _, critic = modules(cfg, 1)
    z = dist.support(cfg.num_atoms, cfg.v_min, cfg.v_max)
    logits = networks.apply_critics(critic, res.params.critic, jnp.zeros((5, 1)), jnp.linspace(-1, 1, 5)[:, None])
    np.testing.assert_allclose(np.asarray(dist.expected_value(logits, z)), expected, atol=0.05)
    atom = int(round((expected - cfg.v_min) / 0.25))
    assert np.asarray(jax.nn.softmax(logits, axis=-1))[..., atom].min() > 0.9
    assert abs(res.metrics[-1]["q_mean"] - expected) < 0.05


@pytest.mark.slow  # minutes; the actor loss itself is checked in test_actor_loss_is_minus_critic_1s_expected_value
def test_c51_actor_finds_the_optimal_action():
    """action_reward: reward -(a - 0.5 obs[0])^2, every step terminates: mu(s) = 0.5 s[0], Q = the reward."""
    cfg = ddpg.Config.paper(actor_hidden=(64, 64, 64), critic_hidden=(64, 64, 64), num_envs=8, updates_per_iteration=8,
                            batch_size=64, buffer_size=4096, warmup_steps=0, gamma=0.5, tau=0.05, noise_sigma=0.5,
                            critic_type="c51", num_atoms=51, v_min=-2.5, v_max=0.5)
    res = ddpg.train(ProbeEnv("action_reward"), cfg, seed=0, num_env_steps=8 * 400, iterations_per_chunk=400)
    actor, critic = modules(cfg, 1)
    obs = np.stack([np.linspace(-0.9, 0.9, 7), np.zeros(7)], axis=1).astype(np.float32)
    np.testing.assert_allclose(np.asarray(actor.apply(res.params.actor, obs))[:, 0], 0.5 * obs[:, 0], atol=0.05)
    logits = networks.apply_critics(critic, res.params.critic, jnp.asarray(obs), jnp.full((7, 1), 0.5))[0]
    z = dist.support(cfg.num_atoms, cfg.v_min, cfg.v_max)
    np.testing.assert_allclose(np.asarray(dist.expected_value(logits, z)), -np.square(0.5 - 0.5 * obs[:, 0]), atol=0.05)
