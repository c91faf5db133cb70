"""`train.tensorboard`: config round trip, the clear error without tensorboardX, event files that equal
metrics.csv (a committed run's rows), resume without duplicate steps; the training figure's MAE panel.
No jax compile here; training with tensorboard on is checked in test_pipeline.py."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from exojax import cli
from exojax.experiment import load_experiment, save_resolved
from exojax.pipeline import runs
from exojax.pipeline import tensorboard as tb

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
RUN = REPO / "docs" / "results" / "driver" / "ddpg" / "members" / "0"  # a committed run's metrics.csv


def test_tensorboard_field_round_trips_through_config_toml(tmp_path: Path):
    assert load_experiment(TINY).train.tensorboard is False  # off by default
    cfg = load_experiment(TINY, ["train.tensorboard=true"])
    assert cfg.train.tensorboard is True
    text = save_resolved(cfg, tmp_path / "config.toml").read_text()
    assert "tensorboard = true" in text.split("[train]")[1].split("[")[0]
    assert load_experiment(tmp_path / "config.toml") == cfg
    assert "tensorboard = false" in save_resolved(load_experiment(TINY), tmp_path / "off.toml").read_text()


@pytest.mark.parametrize("command", ["train", "sweep"])
def test_missing_tensorboardx_is_a_clear_error_before_any_folder(tmp_path: Path, monkeypatch, capsys, command):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # `import tensorboardX` now fails
    out = tmp_path / "run"
    args = [command, "--config", str(TINY), "--set", "train.tensorboard=true", "--out", str(out)]
    assert cli.main(args + (["--seeds", "0-1"] if command == "sweep" else [])) == 2
    err = capsys.readouterr().err
    assert "train.tensorboard = true" in err and "tensorboardX" in err and "pip install" in err, err
    assert "exojax[tensorboard]" in err and "Traceback" not in err
    assert not out.exists()


def test_missing_tensorboardx_refuses_resume_of_a_tensorboard_run(tmp_path: Path, monkeypatch, capsys):
    run = tmp_path / "run"
    run.mkdir()
    from exojax import __version__

    save_resolved(load_experiment(TINY, ["train.tensorboard=true"]).replace(exojax_version=__version__),
                  run / runs.CONFIG)
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    assert cli.main(["train", "--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"train.tensorboard = true in {run / runs.CONFIG}" in err and "pip install" in err, err
    assert sorted(p.name for p in run.iterdir()) == [runs.CONFIG]


def _check_events_equal_rows(folder: Path, rows: list[dict]) -> None:
    """Every finite numeric cell of every row is one scalar at step env_steps, equal to float32(cell)."""
    events = tb.read_scalars(folder)
    want: dict[str, list[tuple[int, float]]] = {}
    for r in rows:
        for k, v in r.items():
            if k == "env_steps" or v in ("", None):
                continue
            x = float(v)
            if math.isfinite(x):
                want.setdefault(k, []).append((int(r["env_steps"]), float(np.float32(x))))
    assert set(events) == set(want)
    for tag, series in want.items():
        assert events[tag] == series, tag  # every step once, in order, with the CSV's value


def test_event_files_equal_the_metrics_rows_and_resume_writes_each_step_once(tmp_path: Path):
    rows = runs.read_csv(RUN / runs.METRICS)
    assert len(rows) > 10 and "mae_knee_deg" in rows[0] and "critic_loss" in rows[0]
    board = tb.MetricsBoard(tmp_path)
    for r in rows[:8]:
        board.write(r)
    board.close()
    _check_events_equal_rows(tmp_path / tb.FOLDER, rows[:8])
    # A resume from the checkpoint after row 5: rows 6-8 were written, then recomputed.
    board = tb.MetricsBoard(tmp_path, rows[:5])
    for r in rows[5:]:
        board.write(r)
    board.close()
    _check_events_equal_rows(tmp_path / tb.FOLDER, rows)
    assert len(list((tmp_path / tb.FOLDER).iterdir())) == 1
    steps = [s for s, _ in tb.read_scalars(tmp_path / tb.FOLDER)["critic_loss"]]
    assert steps == [int(r["env_steps"]) for r in rows] and len(set(steps)) == len(steps)


def test_scalars_are_generic_over_columns():
    row = {"chunk": 3, "env_steps": 600, "val_mae_hip_deg": "0.5", "mae_hip_deg": math.nan, "compile_s": None,
           "note": "text", "utd": 0.5}
    assert tb.scalars(row) == {"chunk": 3.0, "val_mae_hip_deg": 0.5, "utd": 0.5}


def test_training_figure_has_mae_per_joint(tmp_path: Path):
    from exojax.eval import figures

    assert figures._mae_columns(["episode_return", "mae_hip_deg", "val_mae_hip_deg", "mae_knee_deg"]) == {
        "hip": [("training", "mae_hip_deg"), ("val", "val_mae_hip_deg")], "knee": [("training", "mae_knee_deg")]}
    out = figures.training_reward(RUN / runs.METRICS, tmp_path / "training_reward.png")
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (720, 720)  # two panels: return, and MAE per joint (6 x 6 in at 120 dpi)
