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
CASES = ("zero", "pd", "computed-torque", "policy", "pd-no-user", "computed-torque-no-user")
# Documented sim-to-sim tolerances (MJX float32 vs native float64, same model and solver
# settings, same spec and initial state), measured on this protocol: see the report in
# docs/results/baselines/README.md.
TRAJ_TOL_DEG = 1.0  # max |angle difference| over an episode, any joint
MAE_TOL_DEG = 0.1  # |per-episode MAE difference|, any joint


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
        sel.append(np.full(n, {"zero": 0, "pd": 0, "computed-torque": 1, "policy": 2}[case.replace("-no-user", "")]))
        gain = 0.0 if case == "zero" else 1.0
        pd_p.append({k: np.broadcast_to(v * gain, (n, 3)) for k, v in pd.params.items()})
        user = 0.0 if case.endswith("no-user") else 1.0
        specs.append(base.replace(kp=base.kp * user, kd=base.kd * user))
    cat = lambda *xs: np.concatenate(xs)  # noqa: E731
    params = {"sel": cat(*sel), "pd": jax.tree_util.tree_map(cat, *pd_p),
              "ct": per_episode_params(ct.params, n * len(CASES)), "pol": per_episode_params(pol.params, n * len(CASES))}
    specs = jax.tree_util.tree_map(cat, *specs)
    # Episode keys repeat per case (seed offsets), so every case starts from the same states.
    res = {}
    ctrl = C.Controller("mixed", mixed, params)
    out = run_specs(env, ctrl, specs, seed=SEED, params_per_episode=True, batch_size=len(CASES) * n)
    for c_i, case in enumerate(CASES):
        sl = slice(c_i * n, (c_i + 1) * n)
        res[case] = {"mae": np.stack([out.metrics[f"mae_{j}_deg"][sl] for j in ("hip", "knee", "ankle")], -1),
                     "angle": out.angle_deg[sl], "failure": out.metrics["failure"][sl],
                     "length": out.metrics["length"][sl], "exo": out.metrics["exo_torque_hip_mean_abs"][sl]}
    # The keys of case c are fold_in(seed, c * n + i): rebuild the same starts natively.
    res["_keys_offset"] = n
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


def test_accuracy_ordering_zero_pd_computed_torque(mjx_results):
    mae = {c: mjx_results[c]["mae"].mean(0) for c in CASES}
    # No exo torque: the user walks their own baseline, several degrees off the desired gait.
    assert (mae["zero"] > 3.0).all()
    # Both baselines track far better than no exo, on every joint.
    assert (mae["pd"] < 0.5 * mae["zero"]).all() and (mae["computed-torque"] < 0.5 * mae["zero"]).all()
    # With a passive user the model is complete: computed torque is then the most accurate.
    assert (mae["computed-torque-no-user"] < mae["pd-no-user"]).all()
    assert (mae["computed-torque-no-user"] < 1.0).all()
    # The unknown user torque is what costs computed torque its accuracy.
    assert (mae["computed-torque"] > mae["computed-torque-no-user"]).all()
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
    # The MJX run of this case used keys fold_in(seed, c * n + i): shift the protocol's keys so.
    offset = CASES.index(case) * mjx_results["_keys_offset"]
    res = N.run_protocol_native(native, prot, ctrl, seed=SEED, key_offset=offset)
    mae = np.stack([res.metrics[f"mae_{j}_deg"] for j in ("hip", "knee", "ankle")], -1)
    ref = mjx_results[case]
    traj_diff = np.nanmax(np.abs(res.angle_deg - ref["angle"]))
    mae_diff = np.abs(mae - ref["mae"]).max()
    print(f"{case}: max trajectory difference {traj_diff:.3f} deg, max MAE difference {mae_diff:.4f} deg, "
          f"mean MAE native {mae.mean(0).round(3)} vs MJX {ref['mae'].mean(0).round(3)}")
    np.testing.assert_allclose(res.angle_deg[:, 0], ref["angle"][:, 0], atol=1e-3)  # same initial state
    assert traj_diff < TRAJ_TOL_DEG
    assert mae_diff < MAE_TOL_DEG
    assert res.metrics["failure"].sum() == 0
