"""Protocol coverage, table statistics, output naming, bad pattern folders, CLI files (no MJX compile)."""

from __future__ import annotations

import csv
import shutil
from collections import Counter

import numpy as np
import pytest

from exojax import gait
from exojax.eval import protocol as P
from exojax.eval import tables
from exojax.eval.run import output_name
from exojax.sim.env_config import EnvConfig

U = EnvConfig().user


def _build(stage, pats, baseline, **kw):
    return P.build_protocol(stage, pats, baseline, seed=0, kp_range=U.kp_range, kd_range=U.kd_range,
                            torque_limit_range=U.torque_limit_range, **kw)


@pytest.fixture(scope="module")
def sets():
    return gait.load_set("desired"), gait.load_set("baseline"), gait.load_set("unseen")


def test_stage1_covers_every_class_scale_repetition_once(sets):
    desired, baseline, _ = sets
    pats = P.stage_patterns(1, desired)
    assert [p.speed_class for p in pats] == ["very_slow", "slow", "medium", "fast", "natural"]
    prot = _build(1, pats, baseline)
    assert len(prot) == 400
    keys = Counter((r["speed_class"], r["scale"], r["repetition"]) for r in prot.rows)
    assert len(keys) == 5 * 8 * 10 and set(keys.values()) == {1}
    assert sorted({r["scale"] for r in prot.rows}) == list(P.SCALES)
    assert np.all(np.asarray(prot.desired_scale) == np.asarray([r["scale"] for r in prot.rows], np.float32))
    # Users are random but inside the configured ranges, and the same on every build.
    assert U.kp_range[0] <= prot.kp.min() and prot.kp.max() <= U.kp_range[1]
    again = _build(1, pats, baseline)
    assert np.array_equal(prot.baseline_index, again.baseline_index) and np.array_equal(prot.kp, again.kp)
    assert {round(float(x), 1) for x in prot.baseline_scale} <= set(P.SCALES)


def test_stage2_covers_every_unseen_pattern_and_class(sets):
    desired, baseline, unseen = sets
    pats = P.stage_patterns(2, desired, unseen)
    assert len(pats) == len(unseen) == 14
    prot = _build(2, pats, baseline)
    assert len(prot) == 14 * 8 * 10 == 1120
    keys = Counter((r["pattern"], r["scale"], r["repetition"]) for r in prot.rows)
    assert len(keys) == 1120 and set(keys.values()) == {1}
    assert {r["speed_class"] for r in prot.rows} == {"very_slow", "slow", "medium", "fast", "natural"}
    # Each unseen pattern runs at the stride time of its assigned class.
    by_class = {p.speed_class: p.stride_time_s for p in desired if p.statistic == "mean"}
    assert all(p.stride_time_s == by_class[p.speed_class] for p in pats)


def test_validation_stage_is_stage2s_protocol_on_the_validation_set(sets):
    desired, baseline, unseen = sets
    validation = gait.load_set("validation")
    pats = P.stage_patterns("val", desired, validation)
    assert pats.names == validation.names and len(pats) == 8
    by_class = {p.speed_class: p.stride_time_s for p in desired if p.statistic == "mean"}
    assert {p.speed_class for p in pats} == set(by_class)  # rank assignment: every class covered
    assert all(p.stride_time_s == by_class[p.speed_class] for p in pats)
    # slowest two (Schwartz very slow 1.775 s, slow 1.316 s) -> very_slow; fastest (very fast, 0.790 s) -> fast
    assigned = {p.name: p.speed_class for p in pats}
    assert assigned["schwartz2008_very_slow"] == assigned["schwartz2008_slow"] == "very_slow"
    assert assigned["schwartz2008_very_fast"] == "fast"
    prot = _build("val", pats, baseline, scales=(0.6, 1.2), repetitions=1)
    assert len(prot) == 16 and prot.stage == "val"
    # each stage draws its users from its own fixed seed entry: stage 1 and 2 as before, val apart
    for stage, entry in ((1, 1), (2, 2), ("val", 3)):
        ps = pats if stage == "val" else P.stage_patterns(stage, desired, unseen)
        prot = _build(stage, ps, baseline, scales=(1.0,), repetitions=1)
        rng = np.random.default_rng([0, entry, 0xE7A1])
        assert np.array_equal(prot.baseline_index, rng.integers(0, len(baseline), len(ps)))
    with pytest.raises(ValueError, match="stage val needs a non-empty validation pattern set"):
        P.stage_patterns("val", desired, None)
    with pytest.raises(ValueError, match="must be 1, 2 or 'val'"):
        P.stage_patterns(3, desired, unseen)


def test_stage_lists_parse_and_bad_ones_name_the_option():
    assert P.parse_stages("1,val") == (1, "val") and P.parse_stages("all") == (1, 2) and P.parse_stages("2") == (2,)
    assert [P.stage_prefix(s) for s in (1, 2, "val")] == ["stage1", "stage2", "val"]
    for bad in ("3", "1,1", "", "validation"):
        with pytest.raises(ValueError, match="--stages"):
            P.parse_stages(bad)
    from exojax.config import ConfigError
    from exojax.experiment import experiment_from_dict

    cfg = experiment_from_dict({"config_version": 1, "eval": {"stages": [1, "val"]}})
    assert cfg.eval.stages == (1, "val") and cfg.eval.validation_set == "validation"
    with pytest.raises(ConfigError, match='eval.stages = \\[1, 3\\]: must be distinct entries of 1, 2, "val"'):
        experiment_from_dict({"config_version": 1, "eval": {"stages": [1, 3]}})


def test_tables_match_hand_computed_statistics(tmp_path):
    eps = [
        {"speed_class": "slow", "mae_hip_deg": 1.0, "mae_knee_deg": 2.0, "mae_ankle_deg": 0.5},
        {"speed_class": "slow", "mae_hip_deg": 3.0, "mae_knee_deg": 2.0, "mae_ankle_deg": 1.5},
        {"speed_class": "fast", "mae_hip_deg": 2.0, "mae_knee_deg": 5.0, "mae_ankle_deg": 1.0},
    ]
    ov = tables.overall(eps)
    assert [r["joint"] for r in ov] == ["hip", "knee", "ankle"]
    assert ov[0]["mae_deg_mean"] == pytest.approx(2.0) and ov[0]["mae_deg_sd"] == pytest.approx(1.0)
    assert ov[1]["mae_deg_mean"] == pytest.approx(3.0) and ov[1]["mae_deg_sd"] == pytest.approx(np.sqrt(3.0))
    g = tables.grouped(eps, "speed_class")
    slow_hip = next(r for r in g if r["speed_class"] == "slow" and r["joint"] == "hip")
    assert slow_hip["mae_deg_mean"] == pytest.approx(2.0) and slow_hip["mae_deg_sd"] == pytest.approx(np.sqrt(2.0))
    fast_knee = next(r for r in g if r["speed_class"] == "fast" and r["joint"] == "knee")
    assert fast_knee["mae_deg_sd"] == 0.0 and fast_knee["episodes"] == 1
    tables.write_csv(tmp_path / "o.csv", ov)
    with (tmp_path / "o.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["joint", "mae_deg_mean", "mae_deg_sd", "episodes"]
    assert rows[2] == ["knee", "3.0000", "1.7321", "3"]
    assert "| slow | 2.00 ± 1.41 |" in tables.markdown(tables.pivot_by_joint(g, "speed_class"))


def test_output_folder_names_carry_only_given_suffixes(tmp_path):
    assert output_name("policy") == "policy"
    assert output_name("pd", "mujoco") == "pd-mujoco"
    assert output_name("computed-torque", "mjx", tmp_path / "my_patterns") == "computed-torque-my_patterns"
    assert output_name("zero", "mujoco", tmp_path / "p") == "zero-mujoco-p"
    names = {output_name(c, e, p) for c in ("policy", "pd") for e in ("mjx", "mujoco") for p in (None, "a", "b")}
    assert len(names) == 12  # no result overwrites another


def test_malformed_pattern_folder_stops_with_the_loaders_message(tmp_path, capsys):
    from exojax.cli import main

    bad = tmp_path / "mine"
    shutil.copytree(gait.load_set("unseen").folder, bad)
    path = bad / "AB06_v110.csv"
    lines = path.read_text().splitlines()
    lines[5] = "4,40.0,abc,4.0"
    path.write_text("\n".join(lines) + "\n")
    rc = main(["evaluate", "--out", str(tmp_path / "out"), "--patterns", str(bad), "--controller", "zero",
               "--stage", "2"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "AB06_v110.csv" in err and "line 6" in err and "knee_deg" in err
    assert not (tmp_path / "out").exists()


def test_cli_native_run_writes_every_table_and_figure(tmp_path, capsys):
    from exojax.cli import main

    cfg = tmp_path / "exp.toml"
    cfg.write_text('config_version = 1\nname = "t"\n[eval]\nrepetitions = 1\nscales = [1.0]\n')
    rc = main(["evaluate", "--config", str(cfg), "--controller", "zero", "--engine", "mujoco", "--stage", "1",
               "--out", str(tmp_path / "res")])
    assert rc == 0, capsys.readouterr().err
    out = tmp_path / "res" / "zero-mujoco"
    for name in ("overall", "by_speed", "by_subject", "by_scale", "by_baseline_scale", "episodes"):
        assert (out / f"stage1_{name}.csv").is_file(), name
    for fig in ("tracking", "box_speed", "box_subject", "box_scale", "box_baseline_scale"):
        assert (out / f"stage1_{fig}.png").stat().st_size > 1000
    with (out / "stage1_overall.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["joint"] for r in rows] == ["hip", "knee", "ankle"] and rows[0]["episodes"] == "5"
    assert all(float(r["mae_deg_mean"]) > 3.0 for r in rows)  # no exo torque: far from the desired gait
    md = (out / "stage1.md").read_text()
    assert "Overall MAE (deg)" in md and "very_slow" in md and "physics failures: 0" in md
    with (out / "stage1_episodes.csv").open() as fh:
        ep = list(csv.DictReader(fh))
    assert len(ep) == 5 and float(ep[0]["exo_torque_hip_mean_abs"]) == 0.0
    assert float(ep[0]["user_torque_hip_mean_abs"]) > 0


def test_evaluate_run_reads_the_run_folder_and_writes_under_eval(tmp_path):
    from eval_helpers import write_pd_policy

    from exojax.eval.run import evaluate_run
    from exojax.experiment import EvalConfig, ExperimentConfig, save_resolved
    from exojax.pipeline.metrics import columns
    from exojax.sim.observation import observation_layout

    run = tmp_path / "run"
    run.mkdir()
    save_resolved(ExperimentConfig(eval=EvalConfig(seed=4, repetitions=1, scales=(1.0,))), run / "config.toml")
    write_pd_policy(run / "policy", observation_layout(EnvConfig()))
    with (run / "metrics.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns(["hip", "knee", "ankle"]))
        w.writeheader()
        for k in range(5):
            w.writerow({"chunk": k, "env_steps": 1000 * k, "episodes_total": 10 * k, "episode_return": -100 + 10 * k})
    summary = evaluate_run(run, stages=(1,), controller="policy", engine="mujoco")
    out = run / "eval" / "policy-mujoco"
    assert summary["out_dir"] == str(out) and summary["stages"][1]["episodes"] == 5
    assert (out / "stage1_overall.csv").is_file() and (out / "training_reward.png").stat().st_size > 1000
    assert "seed: 4" in (out / "stage1.md").read_text()  # the run's eval.seed
    # The smooth PD policy tracks within a few degrees (the zero controller is > 3 deg off).
    assert all(r["mae_deg_mean"] < 3.5 for r in summary["stages"][1]["overall"])
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        evaluate_run(tmp_path / "nope", stages=(1,))
