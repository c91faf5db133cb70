"""Experiment configs and run-folder rules: strict loading, exact round trip, refusals (no jax compile)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from exojax.config import ConfigError, to_dict
from exojax.experiment import (CONFIG_VERSION, ExperimentConfig, action_names, experiment_from_dict, load_experiment,
                               save_resolved)
from exojax.pipeline import metrics as mlib
from exojax.pipeline import runs
from exojax.pipeline import sweep_grid, sweep_summary

REPO = Path(__file__).resolve().parents[1]
EXPERIMENTS = sorted((REPO / "experiments").glob("*.toml"))


def _write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_experiments_load_and_round_trip(tmp_path: Path):
    assert {p.stem for p in EXPERIMENTS} >= {"paper", "default", "torque", "quick", "tiny"}
    for path in EXPERIMENTS:
        cfg = load_experiment(path)
        out = save_resolved(cfg.replace(exojax_version="9.9.9"), tmp_path / f"{path.stem}.toml")
        again = load_experiment(out)
        assert again == cfg.replace(exojax_version="9.9.9"), path
        assert to_dict(again) == to_dict(cfg.replace(exojax_version="9.9.9"))
        # writing the reloaded config gives the same text: nothing drifts on a second pass
        assert save_resolved(again, tmp_path / "b.toml").read_text() == out.read_text()


def test_default_is_the_driver_and_torque_the_same_learner_on_the_torque_drive():
    default, torque = (load_experiment(REPO / "experiments" / f"{n}.toml") for n in ("default", "torque"))
    assert default.env.drive == "impedance" and default.env.model.physics_dt == 0.001
    assert default.env.driver.joint_range("offset_range_deg") == (0.5, 0.5, 10.0)
    assert torque.env.drive == "torque" and torque.env.model.physics_dt == 0.005
    assert default.agent == torque.agent  # one learner on both drives


def test_paper_config_has_the_papers_values():
    cfg = load_experiment(REPO / "experiments" / "paper.toml")
    a = cfg.agent
    assert cfg.train.num_env_steps == 2_000_000
    assert a.actor_hidden == a.critic_hidden and len(a.actor_hidden) == 3
    assert (a.actor_lr, a.critic_lr, a.gamma, a.tau, a.noise_sigma) == (1e-3, 1e-3, 0.99, 0.001, 0.3)
    assert a.exploration == "gaussian" and not a.twin_critics and a.policy_delay == 1 and a.target_noise == 0
    assert a.utd == 0.125  # 2 M env steps at UTD 1/8 so it fits a CPU budget (paper.toml says why)
    assert cfg.env.actuated == "affected" and cfg.env.torque_limit == 220.0
    assert (cfg.env.w_tracking, cfg.env.w_band, cfg.env.band_deg) == (5.0, 1.0, 20.0)
    assert not (cfg.env.obs.phase or cfg.env.obs.preview_steps or cfg.env.obs.other_leg)  # layout "paper"
    assert cfg.eval.repetitions == 10 and len(cfg.eval.scales) == 8 and cfg.eval.stages == (1, 2)


def test_overrides_apply_and_defaults_fill(tmp_path: Path):
    path = _write(tmp_path, f"config_version = {CONFIG_VERSION}\nname = 'x'\n[agent]\nactor_lr = 1e-3\n")
    cfg = load_experiment(path, ["agent.actor_lr=3e-4", "seed=7", "env.model.pelvis=fixed", "train.save_buffer=false"])
    assert cfg.agent.actor_lr == 3e-4 and cfg.seed == 7 and cfg.env.model.pelvis == "fixed"
    assert cfg.train.save_buffer is False
    assert cfg.agent.critic_lr == ExperimentConfig().agent.critic_lr


@pytest.mark.parametrize("body, needles", [
    ("[agent]\nactor_lrr = 1e-3\n", ["agent.actor_lrr", "unknown"]),
    ("[env.model]\npelvs = 'fixed'\n", ["env.model.pelvs"]),
    ("colour = 'red'\n", ["colour", "unknown"]),
    ("[agent]\nnum_envs = 'many'\n", ["agent.num_envs", "integer"]),
    ("[train]\nsave_buffer = 1\n", ["train.save_buffer", "true or false"]),
    ("seed = 1.5\n", ["seed", "integer"]),
    ("[agent]\ngamma = 1.5\n", ["gamma", "1.5"]),
    ("[train]\nnum_env_steps = 0\n", ["train.num_env_steps", "0"]),
    ("[env]\nscale_range = [0.5, 3.0]\n", ["env.scale_range"]),
    ("[eval]\nstages = [3]\n", ["eval.stages"]),
    ("name = 'a/b'\n", ["name"]),
])
def test_config_errors_name_key_and_file(tmp_path: Path, body: str, needles: list[str]):
    path = _write(tmp_path, f"config_version = 1\n{body}")
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    msg = str(err.value)
    assert str(path) in msg
    for n in needles:
        assert n in msg, msg


@pytest.mark.parametrize("body, key", [
    ("[train]\nnum_env_steps = 0\n", "train.num_env_steps"),
    ("[agent]\ngamma = 1.5\n", "agent.gamma"),
    ("[env.augment]\nprobability = 2.0\n", "env.augment.probability"),
    ("[env.obs]\nphase_noise = 2.0\n", "env.obs.phase_noise"),
])
def test_config_error_names_the_full_key_once(tmp_path: Path, body: str, key: str):
    path = _write(tmp_path, f"config_version = 1\n{body}")
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {key} "), msg
    assert "[" + key.rsplit(".", 1)[0] + "]" not in msg, msg


def test_config_path_not_a_utf8_file(tmp_path: Path):
    with pytest.raises(ConfigError, match="is a directory") as err:
        load_experiment(tmp_path)
    assert str(tmp_path) in str(err.value)
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes("config_version = 1\nname = 'd\u00e9j\u00e0'\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="not valid UTF-8") as err:
        load_experiment(latin1)
    assert str(latin1) in str(err.value)


def test_config_version_missing_or_other(tmp_path: Path):
    with pytest.raises(ConfigError, match=r"config_version is missing"):
        load_experiment(_write(tmp_path, "name = 'x'\n", "a.toml"))
    with pytest.raises(ConfigError, match=r"config_version = 2.*reads config_version 1") as err:
        load_experiment(_write(tmp_path, "config_version = 2\n", "b.toml"))
    assert "b.toml" in str(err.value)
    with pytest.raises(ConfigError, match="integer"):
        experiment_from_dict({"config_version": "1"}, source="x")


def test_bad_override_named(tmp_path: Path):
    path = _write(tmp_path, "config_version = 1\n")
    with pytest.raises(ConfigError) as err:
        load_experiment(path, ["agent.widths=3"])
    assert "agent.widths" in str(err.value) and "--set" in str(err.value)
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_experiment(_write(tmp_path, "config_version = = 1\n", "bad.toml"))
    with pytest.raises(ConfigError, match="does not exist"):
        load_experiment(tmp_path / "missing.toml")


def test_action_names_follow_actuated_sides():
    cfg = ExperimentConfig()
    assert action_names(cfg.env) == ["exo_hip_r", "exo_knee_r", "exo_ankle_r"]
    both = load_experiment_dict({"env": {"actuated": "both", "affected_side": "l"}})
    assert action_names(both.env) == ["exo_hip_l", "exo_knee_l", "exo_ankle_l", "exo_hip_r", "exo_knee_r",
                                      "exo_ankle_r"]


def load_experiment_dict(d: dict) -> ExperimentConfig:
    return experiment_from_dict({"config_version": 1, **d}, source="test")


# ----------------------------------------------------------------------------- run folders
def test_claim_run_dir_rules(tmp_path: Path):
    cfg = load_experiment(REPO / "experiments" / "tiny.toml").replace(exojax_version="0.1.0")
    # default: runs/<name>-seed<N>-<timestamp>, unique
    d, cont = runs.claim_run_dir(cfg, None, root=tmp_path / "runs")
    assert not cont and d.parent == tmp_path / "runs" and d.name.startswith("tiny-seed0-")
    d.mkdir(parents=True)
    # new and empty folders are fine
    assert runs.claim_run_dir(cfg, tmp_path / "new") == (tmp_path / "new", False)
    (tmp_path / "empty").mkdir()
    assert runs.claim_run_dir(cfg, tmp_path / "empty") == (tmp_path / "empty", False)
    # a folder with other files is refused
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(runs.RunFolderError, match="not empty and holds no exojax run"):
        runs.claim_run_dir(cfg, other)
    assert (other / "notes.txt").read_text() == "mine"
    # the same run is continued, a different one refused with the differing keys
    same = tmp_path / "same"
    same.mkdir()
    save_resolved(cfg, same / runs.CONFIG)
    assert runs.claim_run_dir(cfg, same) == (same, True)
    with pytest.raises(runs.RunFolderError, match=r"different run.*agent.actor_lr: 0.001 -> 0.0003"):
        runs.claim_run_dir(cfg.replace(agent=cfg.agent.replace(actor_lr=3e-4)), same)
    with pytest.raises(runs.RunFolderError, match="not a folder"):
        runs.claim_run_dir(cfg, other / "notes.txt")


def test_default_run_dir_never_reuses(tmp_path: Path):
    import datetime as dt

    cfg = ExperimentConfig(name="n", seed=3)
    now = dt.datetime(2024, 5, 6, 7, 8, 9)
    first = runs.default_run_dir(cfg, tmp_path, now)
    assert first.name == "n-seed3-20240506-070809"
    first.mkdir()
    assert runs.default_run_dir(cfg, tmp_path, now).name == "n-seed3-20240506-070809-2"


def test_version_check():
    cfg = ExperimentConfig(exojax_version="0.0.1")
    with pytest.raises(ConfigError, match="written by exojax 0.0.1"):
        runs.check_version(cfg, Path("x/config.toml"), "0.1.0")
    runs.check_version(cfg.replace(exojax_version="0.1.0"), Path("x"), "0.1.0")


def test_lock_refuses_live_owner_takes_stale(tmp_path: Path):
    with runs.RunLock(tmp_path) as lock:
        assert lock.path.is_file()
        with pytest.raises(runs.RunFolderError, match=f"in use by process {os.getpid()}"):
            with runs.RunLock(tmp_path):
                pass
    assert not (tmp_path / runs.LOCK).exists()
    # a lock of a process that is gone is taken over
    import socket

    (tmp_path / runs.LOCK).write_text(json.dumps({"pid": 2**22 + 12345, "host": socket.gethostname()}))
    with runs.RunLock(tmp_path):
        assert json.loads((tmp_path / runs.LOCK).read_text())["pid"] == os.getpid()


def test_read_config_errors(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        runs.read_config(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="config.toml does not exist"):
        runs.read_config(tmp_path)


# ----------------------------------------------------------------------------- metrics rows
def test_chunk_row_columns_and_units():
    m = {"env_steps": 800, "iteration": 200, "updates": 300, "episodes": 3.0, "episodes_total": 7,
         "episode/return": -12.5, "episode/length": 110.0, "reward_mean": -0.1, "episode/abs_err_hip_deg": 2.5,
         "episode/abs_err_knee_deg": 3.5, "episode/abs_err_ankle_deg": 1.5, "terminations": 0.0,
         "critic_loss": 0.2, "actor_loss": float("nan"), "q_mean": -3.0, "utd": 0.5}
    cols = mlib.columns(["hip", "knee", "ankle"])
    row = mlib.chunk_row(m, ["hip", "knee", "ankle"], chunk=4, iterations=50, num_envs=4, updates_per_iteration=2,
                         wall_s=0.5, elapsed_s=2.0, compile_s=12.0)
    assert list(row) == cols
    assert row["mae_knee_deg"] == 3.5 and row["episodes"] == 3 and row["env_steps_per_s"] == 400.0
    assert row["updates_per_s"] == 200.0 and row["compile_s"] == 12.0 and math.isnan(row["actor_loss"])
    line = mlib.progress_line(row, ["hip", "knee", "ankle"], 1600, 65.0)
    assert "800/1,600 (50.0 %)" in line and "2.50/3.50/1.50 deg" in line and "ETA 1:05" in line


def test_csv_writer_round_trip(tmp_path: Path):
    cols = ["a", "b", "c"]
    runs.write_csv(tmp_path / "m.csv", [{"a": 1, "b": 0.1, "c": None}], cols)
    runs.append_csv(tmp_path / "m.csv", {"a": 2, "b": float("nan"), "c": "x"}, cols)
    rows = runs.read_csv(tmp_path / "m.csv")
    assert rows == [{"a": "1", "b": "0.1", "c": ""}, {"a": "2", "b": "", "c": "x"}]


# ----------------------------------------------------------------------------- sweep pieces
def test_parse_seeds():
    assert sweep_grid.parse_seeds("0-7") == list(range(8))
    assert sweep_grid.parse_seeds("0,3,5") == [0, 3, 5]
    assert sweep_grid.parse_seeds("4") == [4]
    assert sweep_grid.parse_seeds("0-2,9") == [0, 1, 2, 9]
    for bad in ("", "a", "3-1", "-1", "1,1"):
        with pytest.raises(ValueError, match="--seeds"):
            sweep_grid.parse_seeds(bad)


def test_grid_sweepable_only():
    agent = ExperimentConfig().agent
    assert sweep_grid.parse_grid(["agent.actor_lr=1e-3,3e-4", "tau=0.005"], agent) == [
        ("actor_lr", [1e-3, 3e-4]), ("tau", [0.005])]
    with pytest.raises(ValueError) as err:
        sweep_grid.parse_grid(["agent.num_envs=8,16"], agent)
    msg = str(err.value)
    assert "agent.num_envs is not sweepable" in msg and "agent.actor_lr" in msg and "agent.noise_sigma" in msg
    with pytest.raises(ValueError, match="env.torque_limit is not sweepable.*sweepable: agent.actor_lr"):
        sweep_grid.parse_grid(["env.torque_limit=100,200"], agent)
    with pytest.raises(ValueError, match=r"--grid agent.gamma=1.5: gamma must be in \[0, 1\]"):
        sweep_grid.parse_grid(["agent.gamma=0.9,1.5"], agent)
    with pytest.raises(ValueError, match="numbers"):
        sweep_grid.parse_grid(["agent.tau=fast"], agent)
    with pytest.raises(ValueError, match="twice"):
        sweep_grid.parse_grid(["agent.tau=0.1", "tau=0.2"], agent)


def test_members_and_summary_statistics():
    members = sweep_grid.members_of([0, 1, 2], [("actor_lr", [1e-3, 3e-4])])
    assert [(m["point"], m["seed"], m["hparams"]["actor_lr"]) for m in members] == [
        (0, 0, 1e-3), (0, 1, 1e-3), (0, 2, 1e-3), (1, 0, 3e-4), (1, 1, 3e-4), (1, 2, 3e-4)]
    for m in members:
        base = 1.0 if m["point"] == 0 else 5.0
        m["mae"] = {"train": {"hip": base + m["seed"], "knee": 2 * base}, "stage1": {"hip": base}}
    rows = sweep_summary.summarize(members, ["actor_lr"])
    by = {(r["actor_lr"], r["source"], r["joint"]): r for r in rows}
    assert by[(1e-3, "train", "hip")]["mae_deg_mean"] == pytest.approx(2.0)
    assert by[(1e-3, "train", "hip")]["mae_deg_sd"] == pytest.approx(1.0)  # SD of 1, 2, 3 (ddof 1)
    assert by[(3e-4, "train", "knee")]["mae_deg_mean"] == 10.0 and by[(3e-4, "train", "knee")]["mae_deg_sd"] == 0.0
    assert by[(3e-4, "stage1", "hip")]["seeds"] == 3
    md = sweep_summary.summary_markdown(rows, ["actor_lr"], "t")
    assert "| 0.001 | train | 3 | 2.00 ± 1.00 | 2.00 ± 0.00 |" in md


def test_eval_overall_from_result_or_csv(tmp_path: Path):
    rows = [{"joint": "hip", "mae_deg_mean": 1.25, "mae_deg_sd": 0.1, "episodes": 4}]
    # evaluate_run's summary: {"out_dir": ..., "stages": {stage: {"overall": rows, ...}}}
    assert runs.eval_overall({"out_dir": "x", "stages": {1: {"overall": rows}}}, tmp_path, 1) == {"hip": 1.25}
    with pytest.raises(KeyError):  # a result without the stage asked for is a bug, not "no table"
        runs.eval_overall({"out_dir": "x", "stages": {2: {"overall": rows}}}, tmp_path, 1)
    assert runs.eval_overall(None, tmp_path, 2) is None
    (tmp_path / "eval" / "policy").mkdir(parents=True)
    runs.write_csv(tmp_path / "eval" / "policy" / "stage2_overall.csv", rows, list(rows[0]))
    assert runs.eval_overall(None, tmp_path, 2) == {"hip": 1.25}
