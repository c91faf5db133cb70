"""Validation during training (`train.eval_every`, `train.export = "best"`) on experiments/tiny.toml.

Three tiny runs share the module: one without validation, one validating after every chunk
and exporting its best actor, and the same run stopped after 3 of 4 chunks, "crashed" (its
newest checkpoint deleted) and resumed from chunk 2's checkpoint. The validation protocol
is the real one (the validation set on the real MJX model, `exojax.eval.validation`).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from exojax import cli
from exojax import policy as np_policy
from exojax import policy_write
from exojax.agents.ddpg.checkpoint import load_extra, load_meta
from exojax.config import ConfigError
from exojax.experiment import experiment_from_dict, make_env
from exojax.pipeline import metrics as mlib
from exojax.pipeline import policy_io, runs
from eval_helpers import checkpoint_arrays

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
VAL = ["--set", "train.eval_every=200", "--set", "train.export=best"]  # 200 env steps = one tiny chunk
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "elapsed_s", "compile_s", "val_wall_s")
JOINTS = ("hip", "knee", "ankle")


def _train(*args: str) -> int:
    return cli.main(["train", *args, "--progress", "lines"])


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("train_validation")


@pytest.fixture(scope="module")
def plain(root: Path) -> Path:
    assert _train("--config", str(TINY), "--out", str(root / "plain")) == 0
    return root / "plain"


@pytest.fixture(scope="module")
def full(root: Path) -> Path:
    assert _train("--config", str(TINY), *VAL, "--out", str(root / "full")) == 0
    return root / "full"


@pytest.fixture(scope="module")
def resumed(root: Path, full: Path) -> Path:
    out = root / "resumed"
    assert _train("--config", str(TINY), *VAL, "--out", str(out), "--stop-after", "3") == 0
    shutil.rmtree(out / runs.CHECKPOINTS / "150")  # the crash: chunk 3's row written, its checkpoint not
    assert cli.main(["train", "--resume", str(out)]) == 0
    return out


def _strip(rows, drop=TIMING):
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def _same_arrays(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
                                    for x, y in zip(a, b))


def _best(run_dir: Path, step: int):
    cfg = runs.read_config(run_dir)
    params, *_ = policy_io.restore_params(cfg, make_env(cfg.env), run_dir / runs.CHECKPOINTS, step=step)
    meta = load_meta(run_dir / runs.CHECKPOINTS, step)
    return meta["extra"].get("best"), load_extra(run_dir / runs.CHECKPOINTS, step, "best", params)


def _same_tree(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return _same_arrays([np.asarray(x) for x in la], [np.asarray(y) for y in lb])


def test_validation_leaves_the_training_bitwise_unchanged(plain: Path, full: Path):
    assert _same_arrays(checkpoint_arrays(plain), checkpoint_arrays(full))
    val_cols = set(mlib.val_columns(JOINTS))
    assert _strip(runs.read_csv(plain / runs.METRICS)) == _strip(runs.read_csv(full / runs.METRICS),
                                                                 (*TIMING, *val_cols))
    with (plain / runs.METRICS).open() as fh:
        assert fh.readline().strip().split(",") == mlib.columns(JOINTS)  # eval_every = 0: no val columns
    assert not (plain / "val_curve.png").exists() and "export" not in runs.read_run_json(plain)


def test_metrics_rows_curve_and_the_best_export(full: Path):
    with (full / runs.METRICS).open() as fh:
        assert fh.readline().strip().split(",") == mlib.columns(JOINTS, validation=True)
    rows = runs.read_csv(full / runs.METRICS)
    assert [int(r["env_steps"]) for r in rows] == [200, 400, 600, 800]  # evaluated after every chunk
    means = []
    for r in rows:
        mae = [float(r[f"val_mae_{j}_deg"]) for j in JOINTS]
        assert all(0.0 < m < 180.0 for m in mae)
        assert float(r["val_mae_mean_deg"]) == pytest.approx(sum(mae) / 3, abs=1e-12)
        means.append(float(r["val_mae_mean_deg"]))
    k = int(np.argmin(means))
    assert max(float(r["val_mae_hip_deg"]) for r in rows) > 3.2  # degrees, not radians
    assert (full / "val_curve.png").stat().st_size > 5000
    info = runs.read_run_json(full)["export"]
    assert info["policy"] == "best" and info["env_steps"] == int(rows[k]["env_steps"])
    assert info["iteration"] == 50 * (k + 1)
    assert info["val_mae_mean_deg"] == means[k]
    man = np_policy.load(full / "policy").manifest
    assert man["checkpoint"] == {"iteration": 50 * (k + 1), "env_steps": 200 * (k + 1), "actor": "online",
                                 "export": "best", "val_mae_mean_deg": means[k]}
    assert "the best validation at env step" in (full / runs.LOG).read_text()
    # the best params are those the exported policy holds, kept in the last checkpoint
    meta, best = _best(full, 200)
    assert meta["iteration"] == 50 * (k + 1) and meta["val_mae_mean_deg"] == means[k]
    cfg = runs.read_config(full)
    again = full.parent / "full-export"
    policy_io.export_params(best, cfg, make_env(cfg.env), again, step=meta["iteration"], env_steps=meta["env_steps"],
                            selected=policy_io.selection(meta))
    assert policy_write.same(full / "policy", again)


def test_exojax_export_of_a_best_run_reexports_the_best(full: Path, capsys):
    assert cli.main(["export", str(full)]) == 0
    out = capsys.readouterr().out
    assert "policy unchanged" in out and "(the best validation)" in out


def test_training_validation_equals_exojax_evaluate_stage_val(full: Path, root: Path):
    from exojax.eval.run import evaluate

    cfg = runs.read_config(full)
    rows = runs.read_csv(full / runs.METRICS)
    k = int(np.argmin([float(r["val_mae_mean_deg"]) for r in rows]))
    summary = evaluate(cfg.env, root / "eval-val", stages=("val",), controller="policy", policy_dir=full / "policy",
                       seed=cfg.eval.seed, scales=cfg.train.eval_scales, repetitions=cfg.train.eval_repetitions,
                       validation_set=cfg.eval.validation_set)
    overall = {r["joint"]: r["mae_deg_mean"] for r in summary["stages"]["val"]["overall"]}
    assert summary["stages"]["val"]["episodes"] == 8 * 3 * 1  # 8 patterns x 3 scales x 1 repetition
    for j in JOINTS:  # the same protocol, env, controller and rollout: the same numbers
        assert overall[j] == pytest.approx(float(rows[k][f"val_mae_{j}_deg"]), rel=1e-12, abs=1e-12)
    assert (root / "eval-val" / "val_overall.csv").is_file() and (root / "eval-val" / "val.md").is_file()


def test_resume_with_validation_is_bitwise_and_keeps_the_best(full: Path, resumed: Path):
    ra, rb = runs.read_csv(full / runs.METRICS), runs.read_csv(resumed / runs.METRICS)
    assert _strip(ra) == _strip(rb)  # val_* columns included: same evaluation points, same numbers
    assert _same_arrays(checkpoint_arrays(full), checkpoint_arrays(resumed))
    assert policy_write.same(full / "policy", resumed / "policy")
    assert runs.read_run_json(full)["export"] == runs.read_run_json(resumed)["export"]
    (ma, pa), (mb, pb) = _best(full, 200), _best(resumed, 200)
    assert ma == mb and _same_tree(pa, pb)
    # the resumed run started from chunk 2's checkpoint: its best came from the checkpoint
    means = [float(r["val_mae_mean_deg"]) for r in ra[:2]]
    m100, p100 = _best(resumed, 100)
    assert m100["iteration"] == 50 * (int(np.argmin(means)) + 1) and m100["val_mae_mean_deg"] == min(means)
    assert _same_tree(p100, _best(full, 100)[1])
    assert "resumed from checkpoint" in (resumed / runs.LOG).read_text()


def test_validator_compiles_once_for_any_actor(plain: Path, full: Path):
    from exojax.eval.validation import Validator

    cfg = runs.read_config(full)
    validator = Validator(cfg)
    first = validator(np_policy.load(plain / "policy"))
    second = validator(np_policy.load(full / "policy"))
    assert validator.trace_count == 1 and len(validator) == 24
    assert first != second and all(math.isfinite(v) for v in (*first.values(), *second.values()))
    rows = runs.read_csv(full / runs.METRICS)
    best = min(rows, key=lambda r: float(r["val_mae_mean_deg"]))
    assert second == {j: float(best[f"val_mae_{j}_deg"]) for j in JOINTS}


def test_validation_settings_are_checked():
    def load(**train):
        return experiment_from_dict({"config_version": 1, "train": train}, source="exp.toml")

    cfg = load(eval_every=1000, export="best", eval_scales=[0.8], eval_repetitions=2)
    assert (cfg.train.eval_every, cfg.train.export, cfg.train.eval_scales) == (1000, "best", (0.8,))
    assert load().train.eval_every == 0 and load().train.export == "last"  # off by default
    for train, msg in (({"export": "best"}, 'train.export = "best" needs train.eval_every > 0'),
                       ({"eval_every": -1}, "train.eval_every = -1: must be >= 0"),
                       ({"eval_every": 10, "eval_scales": []}, "train.eval_scales = []"),
                       ({"eval_every": 10, "eval_repetitions": 0}, "train.eval_repetitions = 0: must be >= 1"),
                       ({"export": "first"}, "train.export = 'first'")):
        with pytest.raises(ConfigError, match="exp.toml") as info:
            load(**train)
        assert msg in str(info.value)


@pytest.mark.slow
def test_sweep_validates_every_member_and_exports_each_best(root: Path):
    out = root / "sweep"
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", *VAL, "--no-eval", "--out", str(out),
                     "--progress", "lines"]) == 0
    for k in range(2):
        d = out / "members" / str(k)
        rows = runs.read_csv(d / runs.METRICS)
        means = [float(r["val_mae_mean_deg"]) for r in rows]
        assert len(means) == 4 and all(math.isfinite(m) for m in means)
        best = int(np.argmin(means))
        man = np_policy.load(d / "policy").manifest
        assert man["checkpoint"]["export"] == "best" and man["checkpoint"]["env_steps"] == 200 * (best + 1)
        assert runs.read_run_json(d)["export"]["val_mae_mean_deg"] == means[best]
        assert (d / "val_curve.png").is_file()
        assert cli.main(["export", str(d)]) == 0  # the best params are in the member's checkpoint
