"""Learner options (n-step returns, LayerNorm, per-env sigma, schedules, AdamW, action smoothness): values, export,
bitwise reproducibility and bitwise resume; each off by default."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from brax.envs.base import Env, State

from ddpg_helpers import check_reproducible_and_resumes, leaves_equal
from exojax import policy as policy_lib
from exojax.agents import ddpg
from exojax.agents.ddpg import losses, networks, nstep, schedules
from exojax.agents.ddpg.state import modules
from exojax.agents.probes import ProbeEnv
from exojax.config import ConfigError, from_dict
from exojax.eval.controllers import _member_params, actor_forward

BASE = ddpg.Config.paper(actor_hidden=(16, 16), critic_hidden=(16, 16), num_envs=4, updates_per_iteration=2,
                         batch_size=16, buffer_size=64, warmup_steps=8)
# One run length for every scheduled config below: 10 chunks of 4 iterations of 4 envs.
STEPS = 160
OPTIONS = {
    "n_step": dict(n_step=3),
    "layer_norm": dict(layer_norm=True),
    "noise_sigma_range": dict(noise_sigma_range=(0.05, 0.6)),
    "schedules": dict(lr_schedule="cosine", lr_floor=0.2, noise_schedule="linear", noise_floor=0.1,
                      schedule_env_steps=STEPS),
    "weight_decay": dict(weight_decay=0.01),
    "smoothness": dict(smooth_temporal=0.5, smooth_spatial=0.3, smooth_sigma=0.1, smooth_weights=(0.5,)),
}
ALL = BASE.replace(twin_critics=True, target_noise=0.2, policy_delay=2, exploration="ou", normalize_observations=True,
                   **{k: v for opts in OPTIONS.values() for k, v in opts.items()})


class CounterEnv(Env):
    """obs = [t], reward = t + 1 at step t of an episode of `length` steps, ended by a time limit
    (truncation) or, with `terminal`, by termination. Deterministic, so n-step rows are known by hand."""

    def __init__(self, length: int, terminal: bool = False) -> None:
        self.length, self.terminal = length, terminal

    def reset(self, rng: jax.Array) -> State:
        zero = jnp.zeros(())
        return State(pipeline_state=None, obs=jnp.zeros((1,)), reward=zero, done=zero, metrics={},
                     info={"rng": rng, "truncation": zero})

    def step(self, state: State, action: jax.Array) -> State:
        t = state.obs[0]
        end = jnp.where(t + 1 >= self.length, 1.0, 0.0)
        trunc = jnp.zeros(()) if self.terminal else end
        return state.replace(obs=state.obs + 1.0, reward=t + 1.0, done=end, info={**state.info, "truncation": trunc})

    @property
    def observation_size(self) -> int:
        return 1

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "counter"


# ---- defaults: nothing new in the state ----

def test_defaults_add_nothing_to_the_state():
    cfg = ddpg.Config()
    assert (cfg.n_step, cfg.layer_norm, cfg.noise_sigma_range, cfg.lr_schedule, cfg.noise_schedule,
            cfg.weight_decay) == (1, False, None, "constant", "constant", 0.0)
    state = ddpg.init(ProbeEnv("constant"), BASE, 0)
    assert state.explore_sigma is None and state.window is None and "discount" not in state.buffer.data
    assert set(state.params.actor["params"]) == {"hidden_0", "hidden_1", "out"}
    assert not cfg.smoothing and not set(state.hparams) & {"smooth_temporal", "smooth_spatial"}


# ---- n-step returns ----

def test_nstep_transition_hand_computed():
    """Three envs, a window of 3 steps, gamma 0.5: no episode end / a time limit at step 1 / a
    termination at step 0 (its next-episode steps carry a NaN reward that must not leak in)."""
    nan = np.nan
    reward = np.array([[1, 1, 1], [2, 2, nan], [3, 100, 7]], np.float32)  # (steps, envs)
    done = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 0]], np.float32)
    terminated = np.array([[0, 0, 1], [0, 0, 0], [0, 0, 0]], np.float32)
    truncated = done - terminated
    next_obs = np.arange(9, dtype=np.float32).reshape(3, 3, 1) + 10  # step j, env e: 10 + 3 j + e
    steps = {"obs": np.arange(9, dtype=np.float32).reshape(3, 3, 1), "action": -np.ones((3, 3, 1), np.float32),
             "reward": reward, "next_obs": next_obs, "terminated": terminated, "truncated": truncated,
             "done": done}
    out = {k: np.asarray(v) for k, v in nstep.transition(jax.tree.map(jnp.asarray, steps), 0.5).items()}
    # env 0: 1 + 0.5 * 2 + 0.25 * 3, bootstrap gamma^3 from step 2's next obs
    # env 1: 1 + 0.5 * 2, the time limit at step 1: bootstrap gamma^2 from its final obs (no 100)
    # env 2: 1, terminated at step 0 (discount gamma, unused: terminated)
    np.testing.assert_array_equal(out["reward"], [2.75, 2.0, 1.0])
    np.testing.assert_array_equal(out["discount"], [0.125, 0.25, 0.5])
    np.testing.assert_array_equal(out["next_obs"][:, 0], [16, 14, 12])
    np.testing.assert_array_equal(out["terminated"], [0, 0, 1])
    np.testing.assert_array_equal(out["truncated"], [0, 1, 0])
    np.testing.assert_array_equal(out["obs"][:, 0], [0, 1, 2])


@pytest.mark.parametrize("length, terminal, expected", [
    # (reward, discount, terminated) by start step t of the episode; next obs is always the final [length]
    (3, False, {0: (1 + 0.5 * 2 + 0.25 * 3, 0.125, 0), 1: (2 + 0.5 * 3, 0.25, 0), 2: (3, 0.5, 0)}),
    (2, True, {0: (1 + 0.5 * 2, 0.25, 1), 1: (2, 0.5, 1)}),
])
def test_nstep_rows_in_the_buffer(length, terminal, expected):
    """n = 3 over episodes of 3 (time limit) and 2 (termination) steps: every window that reaches
    the episode's end is cut there; the first n - 1 iterations insert nothing."""
    cfg = BASE.replace(num_envs=2, n_step=3, gamma=0.5, warmup_steps=1000, buffer_size=64)
    env = CounterEnv(length, terminal)
    state, _ = ddpg.make_train_chunk(env, cfg, 9)(ddpg.init(env, cfg, 0))
    buf = jax.tree.map(lambda x: np.asarray(x)[0], jax.device_get(state.buffer))  # device 0: 1 env
    n = int(buf.size)
    assert n == 9 - 2  # starts 0..6 of the single env
    starts = np.arange(n) % length
    want = np.array([expected[t] for t in starts])
    np.testing.assert_allclose(buf.data["reward"][:n], want[:, 0], rtol=1e-6)
    np.testing.assert_allclose(buf.data["discount"][:n], want[:, 1], rtol=1e-6)
    np.testing.assert_array_equal(buf.data["terminated"][:n], want[:, 2])
    np.testing.assert_array_equal(buf.data["truncated"][:n], 1 - want[:, 2])
    np.testing.assert_array_equal(buf.data["obs"][:n, 0], starts)
    np.testing.assert_array_equal(buf.data["next_obs"][:n, 0], np.full(n, length))


@pytest.mark.slow
def test_nstep_learns_the_discounted_return():
    """A time limit never terminates: Q = 1 / (1 - gamma) with n-step targets too."""
    cfg = ddpg.Config.paper(actor_hidden=(32, 32), critic_hidden=(32, 32), num_envs=8, updates_per_iteration=8,
                            batch_size=64, buffer_size=2048, warmup_steps=0, gamma=0.5, tau=0.05, n_step=3)
    res = ddpg.train(ProbeEnv("constant", horizon=4), cfg, seed=0, num_env_steps=8 * 200, iterations_per_chunk=200)
    _, critic = modules(cfg, 1)
    q = networks.apply_critics(critic, res.params.critic, jnp.zeros((5, 1)), jnp.linspace(-1, 1, 5)[:, None])
    np.testing.assert_allclose(np.asarray(q)[0], 2.0, atol=0.1)


# ---- LayerNorm and its export ----

def test_layer_norm_export_matches_flax(tmp_path: Path):
    cfg = BASE.replace(layer_norm=True, normalize_observations=True, warmup_steps=0, actor_hidden=(24, 16))
    res = ddpg.train(ProbeEnv("action_reward"), cfg, seed=0, num_env_steps=96, iterations_per_chunk=24)
    p = res.params.actor["params"]
    assert set(p) == {"hidden_0", "hidden_1", "ln_0", "ln_1", "out"}
    assert not np.allclose(p["ln_0"]["scale"], 1.0)  # trained, so the export carries real LayerNorm params
    folder = ddpg.export_policy(res, cfg, tmp_path / "pol")
    pol = policy_lib.load(folder)
    assert pol.manifest["network"]["layer_norm"] is True and pol.layer_norm
    obs = np.random.default_rng(0).uniform(-3, 3, (64, 2)).astype(np.float32)
    flax_act = np.asarray(ddpg.make_policy(res)(obs))
    np.testing.assert_allclose(pol(obs), flax_act, atol=1e-5)
    # the jnp evaluation actor (exojax.eval.controllers) runs the exported arrays the same way
    np.testing.assert_allclose(np.asarray(actor_forward(_member_params(pol), jnp.asarray(obs))), flax_act, atol=1e-5)
    # without LayerNorm the same arrays give other actions: the loader really applies it
    plain = policy_lib.Policy({**pol.manifest, "network": {**pol.manifest["network"], "layer_norm": False}},
                              dict(np.load(folder / "actor.npz")))
    assert not np.allclose(plain(obs), flax_act, atol=1e-3)
    with pytest.raises(ValueError, match="layer_norm"):
        ddpg.export_policy(res, cfg.replace(layer_norm=False), tmp_path / "x")


# ---- per-env sigma and schedules ----

def test_noise_sigma_range_per_env_fixed_and_seeded():
    cfg = BASE.replace(num_envs=8, noise_sigma_range=(0.1, 0.4))
    env = ProbeEnv("action_reward")
    a, b, c = (np.asarray(ddpg.init(env, cfg, s).explore_sigma) for s in (0, 0, 1))
    assert a.shape == (2, 4) and np.all((a >= 0.1) & (a <= 0.4)) and len(np.unique(a)) == 8
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    state, _ = ddpg.make_train_chunk(env, cfg, 5)(ddpg.init(env, cfg, 0))
    np.testing.assert_array_equal(np.asarray(state.explore_sigma), a)  # fixed for the run


def test_schedule_factors_and_update_count():
    lin = schedules.factor("linear", 0.1, 10)
    cos = schedules.factor("cosine", 0.2, 10)
    assert schedules.factor("constant", 0.1, 10) is None
    np.testing.assert_allclose([lin(0), lin(5), lin(10), lin(30)], [1.0, 0.55, 0.1, 0.1], rtol=1e-6)
    np.testing.assert_allclose([cos(0), cos(5), cos(10), cos(30)], [1.0, 0.6, 0.2, 0.2], rtol=1e-6)
    cfg = BASE.replace(lr_schedule="linear", schedule_env_steps=STEPS)
    res = ddpg.train(ProbeEnv("constant"), cfg, seed=0, num_env_steps=STEPS, iterations_per_chunk=10)
    assert res.metrics[-1]["updates"] == schedules.total_updates(cfg) == (40 - 1) * 2  # warm-up: 2 iterations
    assert schedules.total_updates(cfg.replace(n_step=3)) == (40 - 2) * 2


def test_lr_schedule_reaches_its_floor_and_noise_schedule_too():
    """With floors 0 the online networks (nearly) stop changing and exploration stops once the schedules end."""
    cfg = BASE.replace(lr_schedule="linear", lr_floor=0.0, noise_schedule="cosine", noise_floor=0.0,
                       schedule_env_steps=64, warmup_steps=0)
    env = ProbeEnv("action_reward")
    chunk = ddpg.make_train_chunk(env, cfg, 4)  # 16 env steps per chunk
    state = ddpg.init(env, cfg, 0)
    snaps = []
    for _ in range(6):
        state, _ = chunk(state)
        # copies: the next chunk donates the state, whose memory host views could share
        snaps.append(jax.tree.map(np.array, jax.device_get((state.params.actor, state.params.critic, state.buffer))))
    def change(a, b):
        return max(float(np.max(np.abs(x - y))) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))

    assert change(snaps[1][:2], snaps[2][:2]) > 1e-4  # still learning before the end
    # lr ~0 from the schedule's end on (XLA may divide by multiplying with a reciprocal: not exactly 0)
    assert change(snaps[4][:2], snaps[5][:2]) < 1e-7
    # actions after the end are the deterministic actor's: rows of the last chunk vs mu(obs)
    actor, _ = modules(cfg, 1)
    buf = jax.tree.map(lambda x: np.asarray(x)[0], snaps[5][2])
    rows = slice(int(buf.pos) - 2 * 4, int(buf.pos))  # 4 iterations x 2 envs on device 0
    mu = np.asarray(actor.apply(jax.tree.map(lambda x: x[0], snaps[5][0]), buf.data["obs"][rows]))
    np.testing.assert_allclose(buf.data["action"][rows], mu, atol=1e-6)


def test_schedule_needs_a_length_and_experiment_fills_it():
    env = ProbeEnv("constant")
    with pytest.raises(ValueError, match="lr_schedule needs schedule_env_steps"):
        ddpg.make_train_chunk(env, BASE.replace(lr_schedule="cosine"), 2)
    from exojax.experiment import ExperimentConfig, TrainConfig, experiment_from_dict

    cfg = ExperimentConfig(agent=BASE.replace(noise_schedule="linear"), train=TrainConfig(num_env_steps=1234))
    assert cfg.agent.schedule_env_steps == 1234
    assert ExperimentConfig(agent=BASE, train=TrainConfig(num_env_steps=1234)).agent.schedule_env_steps == 0
    toml = {"config_version": 1, "agent": {"lr_schedule": "cosine", "n_step": 3, "layer_norm": True,
                                           "noise_sigma_range": [0.1, 0.3], "weight_decay": 1e-3},
            "train": {"num_env_steps": 5000}}
    a = experiment_from_dict(toml).agent
    assert (a.schedule_env_steps, a.n_step, a.layer_norm, a.noise_sigma_range) == (5000, 3, True, (0.1, 0.3))


@pytest.mark.parametrize("table, key", [
    ({"n_step": 6}, "agent.n_step"), ({"n_step": 0}, "agent.n_step"),
    ({"noise_sigma_range": [0.5, 0.1]}, "agent.noise_sigma_range"),
    ({"noise_sigma_range": [0.1]}, "agent.noise_sigma_range"),
    ({"lr_schedule": "step"}, "agent.lr_schedule"), ({"noise_floor": 1.5}, "agent.noise_floor"),
    ({"lr_floor": -0.1}, "agent.lr_floor"), ({"weight_decay": -1.0}, "agent.weight_decay"),
    ({"layer_norm": 1}, "agent.layer_norm"), ({"schedule_env_steps": -5}, "agent.schedule_env_steps"),
])
def test_bad_values_name_the_key(table, key):
    with pytest.raises(ConfigError, match=key):
        from_dict(ddpg.Config, table, source="x.toml", prefix="agent")


# ---- action smoothness (CAPS) ----

@pytest.mark.parametrize("weights", [None, (0.0, 0.5, 2.0)])
def test_smoothness_penalty_by_hand(weights):
    """smoothness = lt mean |mu(s) - mu(s')|_w^2 + ls mean |mu(s) - mu(s + sigma e)|_w^2, |d|_w^2 = sum_i w_i d_i^2
    (w = 1 without weights), e from the given key."""
    cfg = BASE.replace(smooth_temporal=0.7, smooth_spatial=0.2)
    actor, _ = modules(cfg, 3)
    k1, k2, k3, k5 = jax.random.split(jax.random.PRNGKey(0), 4)
    obs, next_obs = jax.random.normal(k1, (8, 3)), jax.random.normal(k2, (8, 3))
    ap = actor.init(k3, obs)
    batch = {"obs": obs, "next_obs": next_obs}
    kw = dict(actor=actor, stats=None, obs_clip=10.0, weights=weights)
    hp = {"smooth_temporal": jnp.float32(0.7), "smooth_spatial": jnp.float32(0.2)}
    got = losses.smoothness(ap, batch, k5, hp, 0.1, **kw)
    mu, mu_next = np.asarray(actor.apply(ap, obs)), np.asarray(actor.apply(ap, next_obs))
    mu_near = np.asarray(actor.apply(ap, obs + 0.1 * jax.random.normal(k5, obs.shape)))
    w = np.ones(3) if weights is None else np.array(weights)
    want = 0.7 * np.mean(np.sum(w * (mu - mu_next) ** 2, -1)) + 0.2 * np.mean(np.sum(w * (mu - mu_near) ** 2, -1))
    np.testing.assert_allclose(float(got), want, rtol=1e-5)
    assert want > 0.0
    zero = {k: jnp.float32(0.0) for k in hp}
    assert float(losses.smoothness(ap, batch, k5, zero, 0.1, **kw)) == 0.0
    if weights is None:  # all ones equal no weights exactly
        assert float(losses.smoothness(ap, batch, k5, hp, 0.1, **{**kw, "weights": (1.0,) * 3})) == float(got)
    else:  # the penalty's gradient does not reach the output row of an action weighted 0
        grads = jax.grad(lambda p: losses.smoothness(p, batch, k5, hp, 0.1, **kw))(ap)
        out = grads["params"]["out"]
        assert float(jnp.abs(out["kernel"][:, 0]).max()) == 0.0 and float(out["bias"][0]) == 0.0
        assert float(jnp.abs(out["kernel"][:, 2]).max()) > 0.0


def test_smoothness_weights_checked():
    """Negative or non-finite weights, and a count that is not the env's action size, are refused by name."""
    for bad in ([], [1.0, -0.1], [float("nan")]):
        with pytest.raises(ValueError, match="smooth_weights"):
            ddpg.Config(smooth_weights=bad)
    cfg = BASE.replace(smooth_temporal=0.5, smooth_weights=(1.0, 1.0, 1.0))
    env = ProbeEnv("action_reward")
    with pytest.raises(ValueError, match="smooth_weights has 3 values; the env has 1 actions"):
        ddpg.train(env, cfg, num_env_steps=16, seed=0)


def test_smoothness_steadies_the_actor():
    """On the probe whose best action follows the observation (a* = 0.5 obs[0], obs independent from step
    to step), the plain actor learns to follow it, and strong penalties hold it much flatter."""
    env = ProbeEnv("action_reward")
    cfg = BASE.replace(actor_lr=3e-3, critic_lr=3e-3)
    obs = jnp.stack([jnp.linspace(-1.0, 1.0, 21), jnp.zeros(21)], axis=1)

    def slope(c: ddpg.Config) -> float:
        result = ddpg.train(env, c, num_env_steps=1600, seed=0, iterations_per_chunk=100)
        actor, _ = modules(c, env.action_size)
        mu = np.asarray(actor.apply(result.params.actor, obs))[:, 0]
        return float(np.polyfit(np.asarray(obs[:, 0]), mu, 1)[0])

    plain = slope(cfg)
    assert 0.25 < plain < 0.75  # it learned a* = 0.5 obs[0]
    assert abs(slope(cfg.replace(smooth_temporal=20.0, smooth_spatial=20.0, smooth_sigma=0.5))) < 0.5 * plain


def test_smoothness_sweeps_only_when_switched_on():
    from exojax.pipeline.sweep_grid import parse_grid

    with pytest.raises(ConfigError, match="agent.smooth_temporal"):
        parse_grid(["agent.smooth_temporal=0,0.1"], ddpg.Config())
    on = ddpg.Config(smooth_temporal=1.0)
    assert parse_grid(["agent.smooth_temporal=0,0.1"], on) == [("smooth_temporal", [0.0, 0.1])]
    with pytest.raises(ValueError, match="smooth_spatial"):
        ddpg.sweep(ProbeEnv("constant"), BASE, seeds=[0, 1], num_env_steps=16,
                   hparams={"smooth_spatial": [0.0, 1.0]})


# ---- reproducibility and resume, one option at a time and all together ----

@pytest.mark.slow  # the default run covers every option at once: test_all_options_reproducible_and_resume_through_train
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_option_reproducible_and_resumes_bitwise(option, tmp_path: Path):
    """Same seed twice -> identical states; 5 chunks, checkpoint, restore, 5 more == 10 straight; another
    seed and the run without the option differ."""
    cfg = BASE.replace(**OPTIONS[option])
    env = ProbeEnv("constant", horizon=3)
    full, _ = check_reproducible_and_resumes(cfg, tmp_path)
    chunk = ddpg.make_train_chunk(env, cfg, 4)
    other = ddpg.init(env, cfg, 8)
    for _ in range(10):
        other, _ = chunk(other)
    assert not leaves_equal(full.params, other.params)
    plain = ddpg.make_train_chunk(env, BASE, 4)
    state = ddpg.init(env, BASE, 7)
    for _ in range(10):
        state, _ = plain(state)
    assert not leaves_equal(full.params, state.params)  # the option does change the run


def test_weight_decay_is_adamw():
    """One AdamW step = the Adam step plus lr * weight_decay * p (decoupled), checked against optax.adamw."""
    params = {"w": jnp.array([1.0, -2.0, 3.0]), "b": jnp.array([0.5])}
    grads = {"w": jnp.array([0.1, 0.2, -0.3]), "b": jnp.array([1.0])}
    opt = losses.optimizer(0.1)
    p, s = params, opt.init(params)
    ref = optax.adamw(1e-2, weight_decay=0.1)
    rp, rs = params, ref.init(params)
    for _ in range(3):
        p, s = losses.adam_step(p, s, grads, jnp.float32(1e-2), opt)
        upd, rs = ref.update(grads, rs, rp)
        rp = jax.tree.map(lambda a, u: a + u, rp, upd)
    for k in params:
        np.testing.assert_allclose(p[k], rp[k], rtol=1e-6)
    assert losses.optimizer(0.0) is losses.ADAM
    plain, _ = losses.adam_step(params, losses.ADAM.init(params), grads, jnp.float32(1e-2))
    decayed, _ = losses.adam_step(params, opt.init(params), grads, jnp.float32(1e-2), opt)
    assert not np.allclose(plain["w"], decayed["w"])


def test_all_options_reproducible_and_resume_through_train(tmp_path: Path):
    env = ProbeEnv("constant", horizon=5)
    kw = dict(seed=3, iterations_per_chunk=10)  # the half run ends on a chunk boundary: same metrics rows
    full = ddpg.train(env, ALL, num_env_steps=STEPS, **kw)
    again = ddpg.train(env, ALL, num_env_steps=STEPS, **kw)
    assert leaves_equal(full.state, again.state)
    ckpt = tmp_path / "run"
    ddpg.train(env, ALL, num_env_steps=STEPS // 2, checkpoint_dir=ckpt, **kw)
    resumed = ddpg.train(env, ALL, num_env_steps=STEPS, checkpoint_dir=ckpt, **kw)
    assert leaves_equal(full.state, resumed.state)
    drop = ("wall_s", "env_steps_per_s", "updates_per_s", "eta_s")
    rows = lambda r: [{k: v for k, v in row.items() if k not in drop} for row in r.metrics]  # noqa: E731
    assert leaves_equal(rows(full), rows(resumed))
    assert full.network["actor"]["layer_norm"] and full.network["critic"]["layer_norm"]  # the result describes its nets
