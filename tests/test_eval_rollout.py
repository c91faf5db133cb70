"""MJX protocol rollouts of the baselines and the exported policy, and their native-MuJoCo twins.

One compiled program serves every MJX case here: the controllers run side by side as one
per-episode-selected controller (zero = the PD law with zero gains), so the module pays
a single MJX compile. Episodes: Stage 1 patterns x scales 0.5, 1.2 x 1 repetition.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import gait
from exojax import policy as np_policy
from exojax.eval import controllers as C
from exojax.eval import native_rollout as N
from exojax.eval import protocol as P
from exojax.eval.rollout import per_episode_params, run_specs, specs_of
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig
from exojax.sim.model import build_model
from exojax.sim.native import NativeExoGaitEnv

from eval_helpers import SMALL_SCALES, write_pd_policy

SEED = 7
CASES = ("zero", "pd", "computed-torque", "policy")
# Documented sim-to-sim tolerances (MJX float32 vs native float64, same model and solver
# settings, same spec and initial state), measured on this protocol: see the report in
# docs/results/baselines/README.md (sim-to-sim).
# Max |angle difference| over an episode, any joint: with exo torque (PD, policy) the two
# engines stay within ~0.7 deg; with none the leg swings under the user's weak PD alone and
# foot-contact timing amplifies float32 / float64 differences (measured ~2 deg).
# The tuned PD (kp up to 9600 N m/rad, saturating for errors above ~1.3 deg) is near
# bang-bang and amplifies them the most (measured ~2.9 deg, MAE 0.23 deg); the test policy
# (a smooth tanh PD) stays within 0.05 deg.
TRAJ_TOL_DEG = {"zero": 3.0, "pd": 4.0, "policy": 0.5}
MAE_TOL_DEG = {"zero": 0.15, "pd": 0.35, "policy": 0.05}  # |per-episode MAE difference|, any joint


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cfg = EnvConfig()
    model = build_model(cfg.model)
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    pats = P.stage_patterns(1, desired)
    env = ExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=SEED, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=SMALL_SCALES, repetitions=1)
    policy_dir = write_pd_policy(tmp_path_factory.mktemp("policy"), env.observation_layout)
    return {"cfg": cfg, "model": model, "env": env, "prot": prot, "pats": pats, "baseline": baseline,
            "policy_dir": policy_dir}


@pytest.fixture(scope="module")
def mjx_results(setup):
    """Every case of CASES on the same episodes, in one program: case -> RolloutResult slice."""
    env, prot = setup["env"], setup["prot"]
    pd, ct, pol = C.pd(env), C.computed_torque(env), C.policy(env, setup["policy_dir"])

    def mixed(p, obs, state):
        a = [pd.fn(p["pd"], obs, state), ct.fn(p["ct"], obs, state), pol.fn(p["pol"], obs, state)]
        return jnp.select([p["sel"] == 0, p["sel"] == 1], a[:2], a[2])

    n = len(prot)
    base = specs_of(prot)
    sel, pd_p, specs = [], [], []
    for case in CASES:
        sel.append(np.full(n, {"zero": 0, "pd": 0, "computed-torque": 1, "policy": 2}[case]))
        gain = 0.0 if case == "zero" else 1.0
        pd_p.append({k: np.broadcast_to(v * gain, (n, 3)) for k, v in pd.params.items()})
        specs.append(base)
    cat = lambda *xs: np.concatenate(xs)  # noqa: E731
    params = {"sel": cat(*sel), "pd": jax.tree_util.tree_map(cat, *pd_p),
              "ct": per_episode_params(ct.params, n * len(CASES)),
              "pol": per_episode_params(pol.params, n * len(CASES))}
    specs = jax.tree_util.tree_map(cat, *specs)
    # Every case starts episode i from the same state (key index i).
    res = {}
    ctrl = C.Controller("mixed", mixed, params)
    out = run_specs(env, ctrl, specs, seed=SEED, params_per_episode=True, batch_size=len(CASES) * n,
                    key_index=np.tile(np.arange(n), len(CASES)))
    for c_i, case in enumerate(CASES):
        sl = slice(c_i * n, (c_i + 1) * n)
        res[case] = {"mae": np.stack([out.metrics[f"mae_{j}_deg"][sl] for j in ("hip", "knee", "ankle")], -1),
                     "angle": out.angle_deg[sl], "failure": out.metrics["failure"][sl],
                     "length": out.metrics["length"][sl], "exo": out.metrics["exo_torque_hip_mean_abs"][sl]}
    return res


def test_episodes_run_to_their_own_length_without_failure(setup, mjx_results):
    env, prot = setup["env"], setup["prot"]
    lengths = env.episode_lengths[prot.desired_index]
    for case in CASES:
        r = mjx_results[case]
        assert np.array_equal(r["length"], lengths), case
        assert r["failure"].sum() == 0, case
        # Trajectories: finite up to the episode's end, NaN after it.
        for i, n in enumerate(lengths):
            assert np.isfinite(r["angle"][i, : n + 1]).all() and np.isnan(r["angle"][i, n + 1 :]).all()


def test_accuracy_ordering_zero_pd_computed_torque(setup, mjx_results):
    mae = {c: mjx_results[c]["mae"].mean(0) for c in CASES}
    small = np.asarray(setup["prot"].desired_scale) < 0.75
    for c in CASES:
        print(f"{c}: MAE hip/knee/ankle {mae[c].round(2)}, "
              f"scale 0.5 only {mjx_results[c]['mae'][small].mean(0).round(2)}")
    # No exo torque: the user walks their own baseline, several degrees off the desired gait.
    assert (mae["zero"] > 3.0).all()
    # Both baselines track far better than no exo, on every joint.
    assert (mae["pd"] < 0.5 * mae["zero"]).all() and (mae["computed-torque"] < 0.5 * mae["zero"]).all()
    # Computed torque is NOT uniformly the most accurate here: the tuned high-gain PD beats it
    # at the knee (docs/results/baselines/README.md has the investigation), so the test only
    # pins what holds, zero < {pd, computed-torque}, and prints the numbers.
    assert mjx_results["zero"]["exo"].max() == 0.0


def test_jnp_actor_matches_numpy_policy(setup):
    pol = np_policy.load(setup["policy_dir"])
    params, _ = C.policy_params(setup["policy_dir"])
    obs = np.random.default_rng(1).normal(0.0, 0.3, (64, pol.obs_size))
    a_np = pol(obs)
    a_jx = np.asarray(jax.vmap(lambda o: C.actor_forward(params, o))(jnp.asarray(obs, jnp.float32)))
    np.testing.assert_allclose(a_jx, a_np, atol=2e-5)
    assert np.abs(a_np).max() > 0.5  # the test exercises the nonlinear range


@pytest.mark.parametrize("case", ["zero", "pd", "policy"])
def test_native_mujoco_matches_mjx(setup, mjx_results, case):
    native = NativeExoGaitEnv(setup["cfg"], model=setup["model"], desired=setup["pats"], baseline=setup["baseline"])
    prot = setup["prot"]
    ctrl = N.make(case, native, policy_dir=setup["policy_dir"])
    res = N.run_protocol_native(native, prot, ctrl, seed=SEED)
    mae = np.stack([res.metrics[f"mae_{j}_deg"] for j in ("hip", "knee", "ankle")], -1)
    ref = mjx_results[case]
    traj_diff = np.nanmax(np.abs(res.angle_deg - ref["angle"]))
    mae_diff = np.abs(mae - ref["mae"]).max()
    print(f"{case}: max trajectory difference {traj_diff:.3f} deg, max MAE difference {mae_diff:.4f} deg, "
          f"mean MAE native {mae.mean(0).round(3)} vs MJX {ref['mae'].mean(0).round(3)}")
    np.testing.assert_allclose(res.angle_deg[:, 0], ref["angle"][:, 0], atol=1e-3)  # same initial state
    assert traj_diff < TRAJ_TOL_DEG[case]
    assert mae_diff < MAE_TOL_DEG[case]
    assert res.metrics["failure"].sum() == 0
    # What users take away: the protocol MAE of native MuJoCo within a small margin of MJX.
    assert np.abs(mae.mean(0) - ref["mae"].mean(0)).max() < 0.05
