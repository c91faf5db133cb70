"""Native MuJoCo = MJX on the layouts behind the published numbers, beyond tests/test_eval_rollout.py's
default env: experiments/torque.toml's env (goal preview 1 / 2 / 4 steps, no phase) driven by the
committed torque-drive policy or the computed-torque baseline, and both legs actuated with the left
leg affected, driven by the PD baseline. Each case is one full-model MJX compile (`slow`); the
episodes are Stage 1 patterns x scales 0.5, 1.2, every other one.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from exojax import gait
from exojax.eval import controllers as C
from exojax.eval import native_rollout as N
from exojax.eval import protocol as P
from exojax.eval.rollout import run_protocol
from exojax.experiment import load_experiment
from exojax.sim.env import ExoGaitEnv
from exojax.sim.env_config import EnvConfig, ObsConfig
from exojax.sim.model import build_model
from exojax.sim.native import NativeExoGaitEnv

from eval_helpers import SMALL_SCALES

REPO = Path(__file__).resolve().parents[1]
TORQUE_POLICY = REPO / "docs" / "results" / "torque" / "policy"
SEED = 5
# Max |angle difference| over an episode (deg), |per-episode MAE difference| (deg), any joint, and
# |protocol MAE difference| per joint (deg), float32 MJX vs float64 native. Measured: 0.71 / 0.016 /
# 0.003 (torque.toml, policy), 0.08 / 0.001 / 0.0003 (both legs, left affected, PD), 9.1 / 0.29 /
# 0.057 (computed torque: its mj_forward probes react to the engines' small differences in contact
# timing, so single samples jump while the episode means stay close).
TOL_DEG = {"torque_toml_policy": (1.5, 0.1, 0.05), "both_left_pd": (1.0, 0.1, 0.05),
           "torque_computed_torque": (12.0, 0.4, 0.1)}


def _cases() -> dict[str, tuple[EnvConfig, str]]:
    torque = load_experiment(REPO / "experiments" / "torque.toml").env
    both_left = dataclasses.replace(EnvConfig(), actuated="both", affected_side="l",
                                    obs=ObsConfig(preview_steps=(1, 2, 4)))
    return {"torque_toml_policy": (torque, "policy"), "both_left_pd": (both_left, "pd"),
            "torque_computed_torque": (torque, "computed-torque")}


@pytest.fixture(scope="module")
def sets():
    desired, baseline = gait.load_set("desired"), gait.load_set("baseline")
    return P.stage_patterns(1, desired), baseline


def _protocol(cfg: EnvConfig, pats, baseline) -> P.Protocol:
    u = cfg.user
    prot = P.build_protocol(1, pats, baseline, seed=SEED, kp_range=u.kp_range, kd_range=u.kd_range,
                            torque_limit_range=u.torque_limit_range, scales=SMALL_SCALES, repetitions=1)
    keep = list(range(0, len(prot), 2))
    arrays = {k: np.asarray(v)[keep] for k, v in prot.__dict__.items() if isinstance(v, np.ndarray)}
    return P.Protocol(stage=prot.stage, patterns=prot.patterns, rows=[prot.rows[i] for i in keep], **arrays)


def _mae(res) -> np.ndarray:
    return np.stack([res.metrics[f"mae_{j}_deg"] for j in ("hip", "knee", "ankle")], -1)


@pytest.mark.slow  # a full-model MJX rollout compile per case
@pytest.mark.parametrize("case", ["torque_toml_policy", "both_left_pd", "torque_computed_torque"])
def test_native_mujoco_matches_mjx_on_the_layout(sets, case):
    cfg, controller = _cases()[case]
    pats, baseline = sets
    model = build_model(cfg.model)
    prot = _protocol(cfg, pats, baseline)
    policy_dir = TORQUE_POLICY if controller == "policy" else None
    env = ExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    native = NativeExoGaitEnv(cfg, model=model, desired=pats, baseline=baseline)
    assert native.observation_layout == env.observation_layout
    if case == "both_left_pd":
        assert env.action_size == 6 and env.observation_layout[0]["name"] == "hip_l.exo_torque"
    ref = run_protocol(env, prot, C.make(controller, env, policy_dir=policy_dir), seed=SEED, batch_size=len(prot))
    res = N.run_protocol_native(native, prot, N.make(controller, native, policy_dir=policy_dir), seed=SEED)
    assert ref.angle_deg.shape == res.angle_deg.shape and ref.angle_deg.shape[-1] == 3 * len(cfg.actuated_sides)
    traj = np.nanmax(np.abs(res.angle_deg - ref.angle_deg))
    mae_diff = np.abs(_mae(res) - _mae(ref)).max()
    print(f"{case}: max trajectory difference {traj:.3f} deg, max MAE difference {mae_diff:.4f} deg, "
          f"MAE native {_mae(res).mean(0).round(3)} vs MJX {_mae(ref).mean(0).round(3)}")
    np.testing.assert_allclose(res.angle_deg[:, 0], ref.angle_deg[:, 0], atol=1e-3)  # same initial state
    assert res.metrics["failure"].sum() == 0 and ref.metrics["failure"].sum() == 0
    np.testing.assert_array_equal(res.metrics["length"], ref.metrics["length"])
    traj_tol, mae_tol, protocol_tol = TOL_DEG[case]
    assert traj < traj_tol and mae_diff < mae_tol
    # The protocol MAE per joint (what the tables report) within a small margin.
    assert np.abs(_mae(res).mean(0) - _mae(ref).mean(0)).max() < protocol_tol
