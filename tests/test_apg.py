"""Gradient fine-tuning (`exojax.agents.apg`): gradients, updates and diagnostics against hand computation.

The env is a line, x' = x + a, with the actor a = w x and the per-step loss x^2, so every
gradient is a polynomial in w and the start states: over a horizon of 2 steps from x0,
x1 = (1 + w) x0, x2 = (1 + w)^2 x0, and d/dw (x1^2 + x2^2) / 2 = (1 + w) x0^2 + 2 (1 + w)^3 x0^2.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State

from exojax.agents import apg
from exojax.agents.ddpg import run_chunks


class Line(Env):
    """x' = x + a, obs = x; episodes never end; x0 uniform in [0.5, 1.5]."""

    def reset(self, rng: jax.Array) -> State:
        x0 = jax.random.uniform(rng, (1,), minval=0.5, maxval=1.5)
        zero = jnp.zeros(())
        return State(pipeline_state=x0, obs=x0, reward=zero, done=zero, metrics={}, info={"truncation": zero})

    def step(self, state: State, action: jax.Array) -> State:
        x = state.obs + action
        return state.replace(pipeline_state=x, obs=x, reward=-jnp.sum(x ** 2))

    @property
    def observation_size(self) -> int:
        return 1

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "line"


class ShiftedLine(Line):
    """x' = x + a + 0.1: the 'accurate' model a SurrogateGradient steps, beside Line's derivatives."""

    def step(self, state: State, action: jax.Array) -> State:
        x = state.obs + action + 0.1
        return state.replace(pipeline_state=x, obs=x, reward=-jnp.sum(x ** 2))


class DoubledLine(Line):
    """x' = x + 2 a: another model, whose derivative dx'/da = 2."""

    def step(self, state: State, action: jax.Array) -> State:
        x = state.obs + 2 * action
        return state.replace(pipeline_state=x, obs=x, reward=-jnp.sum(x ** 2))


def apply_fn(w, obs):
    return w * obs


def square_loss(state):
    return state.obs[0] ** 2, {"x": state.obs[0]}


def two_squares(state):  # gradients of one sign: x^2 and 4 x^2
    x = state.obs[0]
    return jnp.stack([x ** 2, 4 * x ** 2]), {}


def opposed(state):  # x^2 pulls x to 0, (x - 10)^2 to 10: opposite gradients
    x = state.obs[0]
    return jnp.stack([x ** 2, (x - 10) ** 2]), {}


def sqrt_loss(state):  # not finite once x < 0
    return jnp.sqrt(state.obs[0]), {"x": state.obs[0]}


def hand_gradient(w: float, x0: np.ndarray) -> np.ndarray:
    """Per-env d/dw of the mean over 2 steps of x^2."""
    return (1 + w) * x0 ** 2 + 2 * (1 + w) ** 3 * x0 ** 2


CONFIG = apg.Config(horizon=2, num_envs=2, num_updates=1, learning_rate=0.01, max_grad_norm=100.0, remat=False)


def start(w: float, config: apg.Config = CONFIG):
    return apg.init(Line(), apply_fn, jnp.asarray([w], jnp.float32), config, seed=3, spread_steps=1)


def test_one_update_follows_the_hand_gradient_and_adams_first_step():
    w = -0.5
    state = start(w)
    x0 = np.asarray(state.env_state.obs).reshape(-1).astype(np.float64)
    g = hand_gradient(w, x0).mean()  # both devices' envs, pmean-ed
    state, m = apg.make_chunk(Line(), apply_fn, square_loss, CONFIG, 1)(state)
    m = jax.device_get(m)
    np.testing.assert_allclose(m["grad_norm"][0], abs(g), rtol=1e-5)
    loss = (((1 + w) * x0) ** 2 + ((1 + w) ** 2 * x0) ** 2).mean() / 2
    np.testing.assert_allclose(m["loss"][0], loss, rtol=1e-5)
    assert m["skipped"][0] == 0
    # Adam's first step is lr * g / (|g| + eps): lr against the gradient's sign
    np.testing.assert_allclose(np.asarray(state.params)[:, 0], w - CONFIG.learning_rate * np.sign(g), rtol=1e-5)
    # the next update starts where this one ended: x2 = (1 + w)^2 x0
    np.testing.assert_allclose(np.asarray(state.env_state.obs).reshape(-1), (1 + w) ** 2 * x0, rtol=1e-5)
    assert int(np.asarray(state.iteration)[0]) == 1


def test_training_lowers_the_loss_and_is_bitwise_repeatable():
    config = dataclasses.replace(CONFIG, num_updates=6, chunk_updates=3)
    runs = []
    for _ in range(2):
        loop = run_chunks(lambda n: apg.make_chunk(Line(), apply_fn, square_loss, config, n), start(-0.5, config),
                          total_iters=config.num_updates, chunk_iters=config.chunk_updates)
        rows = [row for row, _ in loop]
        runs.append((np.asarray(loop.state.params), rows))
    (p0, rows0), (p1, rows1) = runs
    np.testing.assert_array_equal(p0, p1)
    assert [r["loss"] for r in rows0] == [r["loss"] for r in rows1]
    assert len(rows0) == 2 and all(r["skipped"] == 0 for r in rows0)
    # w moves toward -1, where x stops at 0: the loss of the second chunk is below the first's
    assert rows0[1]["loss"] < rows0[0]["loss"]
    assert abs(p0[0, 0] + 1) < 0.5


def test_a_non_finite_gradient_leaves_the_params_and_is_counted():
    w = -3.0  # x1 = -2 x0 < 0: sqrt has no real value, the gradient is NaN
    state = start(w)
    state, m = apg.make_chunk(Line(), apply_fn, sqrt_loss, CONFIG, 1)(state)
    m = jax.device_get(m)
    assert m["skipped"][0] == 1 and not np.isfinite(m["grad_norm"][0])
    np.testing.assert_array_equal(np.asarray(state.params)[:, 0], w)


def test_gradient_stats_match_the_per_env_hand_gradients():
    w = -0.5
    one_device = apg.init(Line(), apply_fn, jnp.asarray([w], jnp.float32),
                          dataclasses.replace(CONFIG, num_envs=5), seed=1, spread_steps=1,
                          devices=jax.local_devices()[:1])
    starts = jax.tree_util.tree_map(lambda x: x[0], one_device.env_state)
    x0 = np.asarray(starts.obs).reshape(-1).astype(np.float64)
    stats = jax.device_get(apg.gradient_stats(Line(), apply_fn, square_loss, jnp.asarray([w]), starts, (1, 2),
                                              remat=True))
    per_h = {1: 2 * (1 + w) * x0 ** 2, 2: hand_gradient(w, x0)}
    for i, h in enumerate((1, 2)):
        g = per_h[h]
        np.testing.assert_allclose(stats["norm_median"][i], np.median(np.abs(g)), rtol=1e-5)
        np.testing.assert_allclose(stats["norm_max"][i], np.abs(g).max(), rtol=1e-5)
        snr = g.mean() ** 2 / (np.mean((g - g.mean()) ** 2) / len(g))
        np.testing.assert_allclose(stats["snr"][i], snr, rtol=1e-4)
        assert stats["nan_share"][i] == 0
    np.testing.assert_allclose(stats["loss"][1], np.mean((((1 + w) * x0) ** 2 + ((1 + w) ** 2 * x0) ** 2) / 2),
                               rtol=1e-5)


def test_pareto_takes_the_smaller_of_aligned_gradients_and_stops_between_opposed_ones():
    w = -0.5
    pareto = dataclasses.replace(CONFIG, combine="pareto")
    state = start(w, pareto)
    x0 = np.asarray(state.env_state.obs).reshape(-1).astype(np.float64)
    _, m = apg.make_chunk(Line(), apply_fn, two_squares, pareto, 1)(state)
    m = jax.device_get(m)
    # gradients g and 4 g: the min-norm point of their hull is g itself (weights 1, 0)
    np.testing.assert_allclose(m["grad_norm"][0], abs(hand_gradient(w, x0).mean()), rtol=1e-4)
    np.testing.assert_allclose([m["weight_0"][0], m["weight_1"][0]], [1.0, 0.0], atol=1e-4)
    _, m = apg.make_chunk(Line(), apply_fn, opposed, pareto, 1)(start(w, pareto))
    m = jax.device_get(m)
    # opposite gradients: 0 is in their hull (no direction lowers both), at weights |g2|, |g1| over their sum
    g1 = hand_gradient(w, x0).mean()
    x1, x2 = (1 + w) * x0, (1 + w) ** 2 * x0
    g2 = ((x1 - 10) * x0 + (x2 - 10) * 2 * (1 + w) * x0).mean()
    assert g1 > 0 > g2
    assert m["grad_norm"][0] < 1e-3 * g1
    np.testing.assert_allclose([m["weight_0"][0], m["weight_1"][0]], np.array([-g2, g1]) / (g1 - g2), atol=1e-3)


def test_simplex_projection_by_hand():
    for v, want in (([0.5, 0.5, 0.5], [1 / 3] * 3), ([2.0, 0.0, -1.0], [1.0, 0.0, 0.0]),
                    ([0.6, 0.6, -1.0], [0.5, 0.5, 0.0]), ([0.2, 0.3, 0.5], [0.2, 0.3, 0.5])):
        np.testing.assert_allclose(apg.simplex_projection(jnp.asarray(v)), want, atol=1e-6)
    gram = jnp.asarray([[1.0, -2.0], [-2.0, 4.0]])  # 1-D gradients g1 = 1, g2 = -2: |w1 g1 + w2 g2|^2
    w = apg.min_norm_weights(gram)
    np.testing.assert_allclose(w, [2 / 3, 1 / 3], atol=1e-4)  # 2/3 * 1 - 1/3 * 2 = 0


def test_a_surrogate_gradient_env_follows_the_forward_values_with_the_other_derivatives():
    w, one = -0.5, dataclasses.replace(CONFIG, horizon=1)
    env = apg.SurrogateGradient(DoubledLine(), ShiftedLine())
    state = apg.init(env, apply_fn, jnp.asarray([w], jnp.float32), one, seed=3, spread_steps=1)
    x0 = np.asarray(state.env_state.obs).reshape(-1).astype(np.float64)
    state, m = apg.make_chunk(env, apply_fn, square_loss, one, 1)(state)
    x1 = (1 + w) * x0 + 0.1  # the forward model's value
    np.testing.assert_allclose(np.asarray(state.env_state.obs).reshape(-1), x1, rtol=1e-5)
    # d/dw x1^2 = 2 x1 dx1/dw: x1 the forward model's, dx1/dw = 2 x0 the differentiable model's
    np.testing.assert_allclose(jax.device_get(m)["grad_norm"][0], abs((2 * x1 * 2 * x0).mean()), rtol=1e-5)


def test_bad_config_values_name_the_key():
    with pytest.raises(ValueError, match="finetune.horizon"):
        apg.Config(horizon=0)
    with pytest.raises(ValueError, match="finetune.loss"):
        apg.Config(loss="mse")
    with pytest.raises(ValueError, match="finetune.num_envs = 3 must be a multiple of the device count 2"):
        apg.init(Line(), apply_fn, jnp.zeros((1,)), apg.Config(num_envs=3), seed=0, spread_steps=1)


def squared_tail(c: float):
    """A value function c x^2 of the end state: the hand-computable SHAC tail."""
    return lambda w, state: c * state.obs[0] ** 2


def test_the_value_tail_adds_its_weighted_hand_gradient():
    w, c, weight = -0.5, 3.0, 0.5
    config = dataclasses.replace(CONFIG, value_weight=weight)
    state = start(w, config)
    x0 = np.asarray(state.env_state.obs).reshape(-1).astype(np.float64)
    # tail = weight c x2^2 / H with x2 = (1 + w)^2 x0: d/dw = weight c 4 (1 + w)^3 x0^2 / 2
    g = (hand_gradient(w, x0) + weight * c * 2 * (1 + w) ** 3 * x0 ** 2).mean()
    _, m = apg.make_chunk(Line(), apply_fn, square_loss, config, 1, value_fn=squared_tail(c))(state)
    m = jax.device_get(m)
    np.testing.assert_allclose(m["grad_norm"][0], abs(g), rtol=1e-5)
    x2 = (1 + w) ** 2 * x0
    loss = ((((1 + w) * x0) ** 2 + x2 ** 2) / 2 + weight * c * x2 ** 2 / 2).mean()
    np.testing.assert_allclose(m["loss"][0], loss, rtol=1e-5)


class EndingLine(Line):
    """Line whose episodes end at every step: the rollout's end state is always a fresh episode's."""

    def step(self, state: State, action: jax.Array) -> State:
        return super().step(state, action).replace(done=jnp.ones(()))


def test_no_tail_after_an_episode_ends_inside_the_horizon_and_none_without_a_value_fn():
    config = dataclasses.replace(CONFIG, value_weight=1.0)
    metrics = []
    for cfg, value_fn in ((CONFIG, None), (config, squared_tail(100.0))):
        state = apg.init(EndingLine(), apply_fn, jnp.asarray([-0.5], jnp.float32), cfg, seed=3, spread_steps=1)
        _, m = apg.make_chunk(EndingLine(), apply_fn, square_loss, cfg, 1, value_fn=value_fn)(state)
        metrics.append(jax.device_get(m))
    assert metrics[0]["loss"][0] == metrics[1]["loss"][0]
    assert metrics[0]["grad_norm"][0] == metrics[1]["grad_norm"][0]
    with pytest.raises(ValueError, match="finetune.value_weight = 1.0 needs a value function"):
        apg.make_chunk(Line(), apply_fn, square_loss, config, 1)
    with pytest.raises(ValueError, match="finetune.value_weight = -1"):
        apg.Config(value_weight=-1.0)
