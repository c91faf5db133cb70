"""`exojax evaluate --stage robust` and the safety metrics of every evaluation.

The grid runs on a run folder made without training (experiments/tiny.toml resolved, plus the
PD-like test policy of eval_helpers), cut to two conditions and one scale; its one MJX compile
of the episode program takes a minute or more, so those tests are `slow`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from exojax import cli
from exojax.eval import robust
from exojax.eval.rollout import SAFETY, _summarise, safety_update, safety_zeros
from exojax.experiment import load_experiment, save_resolved
from exojax.sim.observation import observation_layout

from eval_helpers import write_pd_policy

TINY = Path(__file__).resolve().parents[1] / "experiments" / "tiny.toml"
COLUMNS = ["condition", "level", "joint", "mae_deg_mean", "mae_deg_sd", "episodes", "failures"]
GRID = (robust.Condition("obs_latency", "ms", (0.0, 20.0), 0.0), robust.Condition("torque_scale", "x", (0.8, 1.0), 1.0))


def _read(path: Path) -> list[dict]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A run folder without training: the resolved tiny experiment and an exported test policy."""
    run = tmp_path_factory.mktemp("robust") / "run"
    run.mkdir()
    cfg = load_experiment(TINY)
    save_resolved(cfg, run / "config.toml")
    write_pd_policy(run / "policy", observation_layout(cfg.env))
    return run


@pytest.fixture(scope="module")
def grid_run(tiny_run: Path) -> Path:
    run = tiny_run
    mp = pytest.MonkeyPatch()
    mp.setattr(robust, "CONDITIONS", GRID)
    mp.setattr(robust, "SCALES", (1.0,))
    try:
        assert cli.main(["evaluate", str(run), "--stage", "robust"]) == 0
    finally:
        mp.undo()
    return run / "eval" / "policy"


@pytest.mark.slow
def test_robust_writes_the_grid_with_the_exact_columns(grid_run: Path):
    rows = _read(grid_run / "robust_overall.csv")
    assert list(rows[0]) == COLUMNS
    assert [(r["condition"], float(r["level"]), r["joint"]) for r in rows] == [
        (c.name, lv, j) for c in GRID for lv in c.levels for j in ("hip", "knee", "ankle")]
    assert {int(r["episodes"]) for r in rows} == {5} and {int(r["failures"]) for r in rows} == {0}
    mae = {(r["condition"], float(r["level"]), r["joint"]): float(r["mae_deg_mean"]) for r in rows}
    for j in ("hip", "knee", "ankle"):  # the one nominal block stands for both nominal levels
        assert mae[("obs_latency", 0.0, j)] == mae[("torque_scale", 1.0, j)]
        assert mae[("obs_latency", 20.0, j)] != mae[("obs_latency", 0.0, j)]
    for name in ("robust.md", "robust.png", "robust_episodes.csv", "robust_safety.csv", "robust_settings.json"):
        assert (grid_run / name).is_file(), name
    settings = json.loads((grid_run / "robust_settings.json").read_text())
    assert settings["conditions"]["obs_latency"]["levels"] == [0.0, 20.0] and settings["scales"] == [1.0]
    episodes = _read(grid_run / "robust_episodes.csv")
    assert len(episodes) == 3 * 5  # nominal + two non-nominal blocks
    assert not list(grid_run.glob("stage*"))  # a robust evaluation writes robust_* only


@pytest.mark.slow
def test_robust_safety_follows_the_torque_scale(grid_run: Path):
    rows = {(r["condition"], float(r["level"]), r["joint"]): r for r in _read(grid_run / "robust_safety.csv")}
    for j in ("hip", "knee", "ankle"):
        low, nominal = rows[("torque_scale", 0.8, j)], rows[("torque_scale", 1.0, j)]
        assert float(low["exo_torque_peak_nm_max"]) <= 0.8 * 220.0 + 1e-3
        assert float(nominal["exo_torque_peak_nm_max"]) <= 220.0 + 1e-3
        for key in ("at_torque_limit_pct_mean", "at_joint_limit_pct_mean"):
            assert 0.0 <= float(nominal[key]) <= 100.0
        assert float(nominal["exo_torque_rate_rms_nm_s_mean"]) > 0 and float(nominal["user_torque_abs_nm_mean"]) > 0


def test_robust_refuses_other_settings_and_the_native_engine(tiny_run: Path, capsys):
    """Before any compile: a folder with a robust evaluation of other settings, the mujoco engine."""
    run = tiny_run
    folder = run / "refusal" / "policy"
    folder.mkdir(parents=True)
    (folder / "robust_overall.csv").write_text("condition\n")
    (folder / robust.SETTINGS).write_text(json.dumps({"controller": "policy", "engine": "mjx", "seed": 99}))
    (folder / "stage1_overall.csv").write_text("joint\n")  # a stage evaluation beside it does not count
    assert cli.main(["evaluate", str(run), "--stage", "robust", "--out", str(run / "refusal")]) == 2
    err = capsys.readouterr().err
    assert "seed: 99 -> 0" in err and "--force" in err, err
    assert cli.main(["evaluate", str(run), "--stage", "robust", "--engine", "mujoco", "--out", str(run / "x")]) == 2
    assert "mjx only" in capsys.readouterr().err


def test_safety_metrics_by_hand():
    """Peak torque, RMS torque rate (from the second step on), peak power, time at the limits."""
    exo = np.array([[100.0, 0.0], [220.0, -50.0], [-220.0, 10.0]])  # 3 steps x 2 joints, N m
    vel = np.array([[1.0, 2.0], [0.5, -1.0], [2.0, 0.0]])
    q = np.array([[0.0, 0.0], [0.5, 1.1], [-0.6, 0.0]])
    ranges = (np.array([-0.5, -0.1]), np.array([1.0, 1.0]))
    acc = safety_zeros(2, np)
    prev = np.zeros(2)
    for t in range(3):
        acc = safety_update(acc, exo[t], prev, float(t > 0), vel[t], q[t], ranges, 220.0, 0.01, 1.0, np)
        prev = exo[t]
    acc = {k: v[None] for k, v in acc.items()}
    base = {k: np.zeros((1,) + s) for k, s in (("steps", ()), ("return", ()), ("failure", ()), ("abs_err", (2,)),
                                                ("abs_exo", (2,)), ("abs_user", (3,)), ("exo_work", (2,)),
                                                ("exo_abs_work", (2,)), ("user_work", (3,)), ("user_abs_work", (3,)))}
    base["steps"][:] = 3
    out = _summarise({**base, **acc}, ("hip", "knee"))
    np.testing.assert_allclose(out["exo_torque_peak_hip"], 220.0)
    np.testing.assert_allclose(out["exo_torque_rate_rms_hip"], np.sqrt((120.0**2 + 440.0**2) / 2) / 0.01)
    np.testing.assert_allclose(out["exo_torque_rate_rms_knee"], np.sqrt((50.0**2 + 60.0**2) / 2) / 0.01)
    np.testing.assert_allclose(out["exo_power_peak_hip"], 440.0)
    np.testing.assert_allclose(out["exo_power_peak_knee"], 50.0)
    np.testing.assert_allclose(out["at_torque_limit_share_hip"], 2 / 3)
    np.testing.assert_allclose(out["at_torque_limit_share_knee"], 0.0)
    np.testing.assert_allclose(out["at_joint_limit_share_hip"], 1 / 3)  # -0.6 < -0.5
    np.testing.assert_allclose(out["at_joint_limit_share_knee"], 1 / 3)  # 1.1 > 1.0
    assert {f"{name}_{j}" for name, _, _ in SAFETY for j in ("hip", "knee")} <= set(out)
