"""GaitTable and lookup: knot values, velocities, periodicity and smoothness, scaling, jit/vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax.gait import GaitTable, Pattern, closed_samples_deg, load_set, lookup, scale

PCT = np.arange(101)


@pytest.fixture(scope="module")
def desired():
    ps = load_set("desired")
    return ps, GaitTable.from_set(ps)


@pytest.fixture(scope="module")
def baseline():
    ps = load_set("baseline")
    return ps, GaitTable.from_set(ps)


def _lookup_all(table, index, phases):
    f = jax.jit(jax.vmap(lookup, in_axes=(None, None, 0)))
    q, qd = f(table, index, jnp.asarray(phases, dtype=jnp.float32))
    return np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)


def test_table_fields(desired) -> None:
    ps, t = desired
    P = len(ps)
    assert t.coef.shape == (P, 100, 4, 3)
    assert t.stride_time.shape == (P,) and t.q_min.shape == (P, 3) and t.q_max.shape == (P, 3)
    np.testing.assert_allclose(t.stride_time, ps.stride_time_s, rtol=1e-6)
    assert t.names == tuple(ps.names) and t.n_patterns == P
    assert [t.speed_class_names[i] for i in np.asarray(t.speed_class_id)] == ps.speed_classes


def test_closed_patterns_pass_through_every_knot(baseline) -> None:
    ps, t = baseline
    for i in (0, 17, len(ps) - 1):
        assert np.array_equal(ps[i].angles_deg[100], ps[i].angles_deg[0])  # closed on disk
        q, _ = _lookup_all(t, i, PCT / 100.0)
        np.testing.assert_allclose(np.rad2deg(q), ps[i].angles_deg, atol=2e-4)


def test_open_seam_is_closed_by_linear_drift(desired) -> None:
    ps, t = desired
    gaps = np.abs(ps.angles_deg[:, 100] - ps.angles_deg[:, 0]).max(axis=1)
    i = int(np.argmax(gaps))
    assert gaps[i] > 0.05  # the shipped desired set has real seam gaps
    q, _ = _lookup_all(t, i, PCT / 100.0)
    expected = closed_samples_deg(ps[i].angles_deg)
    np.testing.assert_allclose(np.rad2deg(q), expected, atol=2e-4)
    np.testing.assert_allclose(expected[0], ps[i].angles_deg[0])  # heel strike value kept
    assert np.abs(expected - ps[i].angles_deg).max() <= gaps[i] + 1e-9


def test_velocity_matches_finite_differences(desired) -> None:
    ps, t = desired
    h = 1e-3
    phases = np.linspace(-0.3, 1.7, 97) + 0.0013  # off the knots, across the seam, negative too
    for i in (0, 6, 14):
        _, qd = _lookup_all(t, i, phases)
        qp, _ = _lookup_all(t, i, phases + h)
        qm, _ = _lookup_all(t, i, phases - h)
        fd = (qp - qm) / (2 * h) / ps[i].stride_time_s  # rad / s
        np.testing.assert_allclose(qd, fd, atol=0.02)  # peak knee speed is ~6 rad/s
        assert np.abs(qd).max() > 2.0


def test_analytic_pattern_values_and_rad_per_s() -> None:
    x = PCT / 100.0
    deg = np.stack([20 + 25 * np.sin(2 * np.pi * x), 30 - 30 * np.cos(2 * np.pi * x), 10 * np.sin(4 * np.pi * x)], 1)
    pat = Pattern(name="sine", set="t", angles_deg=deg, stride_time_s=1.25, speed_class="slow",
                  source="", subject="", statistic="subject")
    t = GaitTable.from_set([pat])
    ph = np.linspace(0, 1, 333, endpoint=False) + 0.0007
    q, qd = _lookup_all(t, 0, ph)
    exact = np.deg2rad(np.stack([20 + 25 * np.sin(2 * np.pi * ph), 30 - 30 * np.cos(2 * np.pi * ph),
                                 10 * np.sin(4 * np.pi * ph)], 1))
    dexact = np.deg2rad(np.stack([25 * 2 * np.pi * np.cos(2 * np.pi * ph), 30 * 2 * np.pi * np.sin(2 * np.pi * ph),
                                  10 * 4 * np.pi * np.cos(4 * np.pi * ph)], 1)) / 1.25
    np.testing.assert_allclose(q, exact, atol=1e-5)
    np.testing.assert_allclose(qd, dexact, atol=2e-4)
    np.testing.assert_allclose(np.rad2deg(t.q_max[0]), [45, 60, 10], atol=1e-2)
    np.testing.assert_allclose(np.rad2deg(t.q_min[0]), [-5, 0, -10], atol=1e-2)


def test_periodic_and_smooth_across_heel_strike(desired) -> None:
    _, t = desired
    ph = np.array([0.0, 0.25, 0.5, 0.73])
    q0, d0 = _lookup_all(t, 3, ph)
    for k in (-3.0, -1.0, 1.0, 2.0, 7.0):
        q, d = _lookup_all(t, 3, ph + k)
        np.testing.assert_allclose(q, q0, atol=1e-5)
        np.testing.assert_allclose(d, d0, atol=1e-4)
    # C2 at every knot, the seam (segment 99 -> segment 0) included: value, slope, curvature.
    c = np.asarray(t.coef[3], dtype=np.float64)  # (100, 4, 3)
    nxt = np.roll(c, -1, axis=0)
    end_val = c[:, 0] + c[:, 1] + c[:, 2] + c[:, 3]
    end_d1 = c[:, 1] + 2 * c[:, 2] + 3 * c[:, 3]
    end_d2 = 2 * c[:, 2] + 6 * c[:, 3]
    np.testing.assert_allclose(end_val, nxt[:, 0], atol=1e-6)
    np.testing.assert_allclose(end_d1, nxt[:, 1], atol=1e-5)
    np.testing.assert_allclose(end_d2, 2 * nxt[:, 2], atol=1e-4)
    qa, da = _lookup_all(t, 3, np.array([1 - 1e-4, 0.0]))
    np.testing.assert_allclose(qa[0], qa[1], atol=2e-4)  # no jump at the seam
    np.testing.assert_allclose(da[0], da[1], atol=2e-2)  # no kink (a kink would be ~0.1-1 rad/s)


def test_q_min_max_bound_the_interpolant(desired) -> None:
    ps, t = desired
    ph = np.linspace(0, 1, 1001)
    for i in range(len(ps)):
        q, _ = _lookup_all(t, i, ph)
        assert np.all(q >= np.asarray(t.q_min[i]) - 1e-5) and np.all(q <= np.asarray(t.q_max[i]) + 1e-5)
        closed = np.deg2rad(closed_samples_deg(ps[i].angles_deg))
        assert np.all(np.asarray(t.q_min[i]) <= closed.min(0) + 1e-6)
        assert np.all(np.asarray(t.q_max[i]) - closed.max(0) < np.deg2rad(0.5))  # no spline overshoot


def test_scale() -> None:
    q = jnp.array([0.4, -0.2, 0.1])
    np.testing.assert_allclose(scale(q, 0.5), [0.2, -0.1, 0.05], rtol=1e-6)
    s = jnp.array([0.5, 1.2])
    np.testing.assert_allclose(jax.vmap(scale, in_axes=(None, 0))(q, s), np.outer([0.5, 1.2], [0.4, -0.2, 0.1]),
                               rtol=1e-6)


def test_jit_vmap_over_envs(desired) -> None:
    ps, t = desired
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(ps), size=64)
    ph = rng.uniform(-2, 3, size=64)

    @jax.jit
    def batched(table, idx, ph, s):
        q, qd = jax.vmap(lookup, in_axes=(None, 0, 0))(table, idx, ph)
        return scale(q, s[:, None]), scale(qd, s[:, None])

    s = rng.uniform(0.5, 1.2, size=64)
    q, qd = batched(t, jnp.asarray(idx), jnp.asarray(ph, jnp.float32), jnp.asarray(s, jnp.float32))
    assert q.shape == (64, 3) and qd.shape == (64, 3)
    for k in (0, 31, 63):
        q1, qd1 = lookup(t, int(idx[k]), float(ph[k]))
        np.testing.assert_allclose(q[k], s[k] * np.asarray(q1), atol=1e-5)
        np.testing.assert_allclose(qd[k], s[k] * np.asarray(qd1), atol=1e-4)
