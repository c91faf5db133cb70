"""`exojax evaluate` without rollouts: Stage 2 timing, never mixing results, printed results, progress.

The rollout (`exojax.eval.run._rollout`), the model build and the figures are stubbed, so
these tests run the planning, checking and writing around an evaluation, never an env.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from exojax import cli, gait
from exojax.eval import run as R
from exojax.eval.rollout import SAFETY
from exojax.gait import JOINTS
from exojax.sim.env_config import EnvConfig


class FakeResult:
    """What write_stage reads of a RolloutResult: per-episode metrics."""

    joint_names = JOINTS

    def __init__(self, n: int) -> None:
        rng = np.random.default_rng(n)
        self.metrics = {"failure": np.zeros(n), "exo_share": np.full(n, 0.5)}
        for j in JOINTS:
            self.metrics[f"mae_{j}_deg"] = rng.uniform(1.0, 3.0, n)
            for k in ("exo_torque_{}_mean_abs", "exo_abs_work_{}_j", "exo_work_{}_j", "user_torque_{}_mean_abs",
                      "user_abs_work_{}_j", "user_work_{}_j"):
                self.metrics[k.format(j)] = np.ones(n)
            for name, _, _ in SAFETY:
                self.metrics[f"{name}_{j}"] = np.ones(n)
        self.angle_deg = self.goal_deg = np.zeros((n, 2, 3))

    def episode_rows(self, rows: list[dict]) -> list[dict]:
        return [{**r, **{k: float(v[i]) for k, v in self.metrics.items()}} for i, r in enumerate(rows)]


@pytest.fixture
def stub(monkeypatch):
    """Stub the model, the rollouts and the figures; returns the list of rollout calls."""
    calls: list[dict] = []

    def fake_rollout(engine, env_config, model, pats, baseline, prot, controller, *, progress, **kw):
        calls.append({"engine": engine, "patterns": pats})
        progress(len(prot), len(prot))
        return FakeResult(len(prot))

    def fake_figure(*args, **kwargs):
        out = next(a for a in (*args, *kwargs.values()) if isinstance(a, Path) and a.suffix == ".png")
        out.write_bytes(b"png")
        return out

    import exojax.sim.model
    from exojax.eval import figures

    monkeypatch.setattr(R, "_rollout", fake_rollout)
    monkeypatch.setattr(exojax.sim.model, "build_model", lambda cfg: None)
    for name in ("tracking", "boxplot", "training_reward"):
        monkeypatch.setattr(figures, name, fake_figure)
    return calls


@pytest.fixture
def mine(tmp_path: Path) -> Path:
    """A user's pattern folder: a copy of the shipped unseen set under another name."""
    folder = tmp_path / "a" / "mine"
    shutil.copytree(gait.load_set("unseen").folder, folder)
    return folder


def _eval(out: Path, **kw):
    kw = {"stages": (2,), "controller": "zero", "engine": "mujoco", "scales": (1.0,), "repetitions": 1,
          "stream": io.StringIO(), **kw}
    return R.evaluate(EnvConfig(), out, **kw), kw["stream"].getvalue()


def test_default_timing_is_assigned_only_for_the_shipped_unseen_set(mine: Path):
    assert R.default_timing(None) == "assigned"
    assert R.default_timing(gait.load_set("unseen").folder) == "assigned"
    assert R.default_timing(mine) == "own"


def test_own_timing_keeps_each_patterns_stride_time_and_class(mine: Path):
    desired, unseen = gait.load_set("desired"), gait.load_set(mine)
    own = R.stage_pattern_set(2, desired, None, unseen, timing="own")
    assigned = R.stage_pattern_set(2, desired, None, unseen, timing="assigned")
    assert [(p.speed_class, p.stride_time_s) for p in own] == [(p.speed_class, p.stride_time_s) for p in unseen]
    assert [p.stride_time_s for p in assigned] != [p.stride_time_s for p in unseen]
    rows = R.assignment(assigned, unseen)
    row = rows[unseen.names.index("AB06_v110")]
    assert row["own_speed_class"] == "natural" and row["own_stride_time_s"] == 1.0686
    assert row["stride_time_s"] == assigned[unseen.names.index("AB06_v110")].stride_time_s


def test_user_patterns_run_at_their_own_timing_and_the_assignment_is_recorded(tmp_path: Path, mine: Path, stub):
    out = tmp_path / "out"
    _, log = _eval(out, patterns=mine)
    unseen = gait.load_set(mine)
    assert [p.stride_time_s for p in stub[0]["patterns"]] == list(unseen.stride_time_s)
    assert "stage 2 timing: own" in log and "AB06_v110 -> natural -> 1.069 s" in log
    settings = json.loads((out / "settings.json").read_text())
    assert settings["timing"] == "own" and settings["patterns"] == str(mine.resolve())
    first = settings["stage2_assignment"][0]
    assert first == {"pattern": "AB06_v110", "speed_class": "natural", "stride_time_s": 1.0686,
                     "own_speed_class": "natural", "own_stride_time_s": 1.0686}
    md = (out / "stage2.md").read_text()
    assert "- timing: own" in md and "### Pattern timing (own" in md and "| AB06_v110 | natural | 1.069 |" in md


def test_shipped_unseen_set_runs_the_papers_assignment(tmp_path: Path, stub):
    out = tmp_path / "out"
    _, log = _eval(out)
    desired = gait.load_set("desired")
    class_time = {p.speed_class: p.stride_time_s for p in desired if p.statistic == "mean"}
    assert all(p.stride_time_s == class_time[p.speed_class] for p in stub[0]["patterns"])
    assert "stage 2 timing: assigned" in log and "(own: natural, 1.069 s)" in log
    rows = json.loads((out / "settings.json").read_text())["stage2_assignment"]
    assert {r["speed_class"] for r in rows} == set(class_time)
    assert "### Pattern timing (assigned" in (out / "stage2.md").read_text()


def test_other_settings_are_refused_before_any_rollout(tmp_path: Path, stub):
    out = tmp_path / "out"
    _eval(out)
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    for kw, named in (({"repetitions": 2}, "repetitions: 1 -> 2"), ({"seed": 3}, "seed: 0 -> 3"),
                      ({"timing": "own"}, "timing: 'assigned' -> 'own'"), ({"stages": (1, 2), "seed": 1}, "seed")):
        with pytest.raises(R.EvalFolderError, match="--force") as info:
            _eval(out, **kw)
        assert named in str(info.value) and str(out) in str(info.value)
    assert len(stub) == 1
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before


def test_another_stage_with_the_same_settings_is_added_beside_the_others(tmp_path: Path, stub):
    out = tmp_path / "out"
    _eval(out)  # stage 2
    stage2 = {f.name: f.read_bytes() for f in out.glob("stage2*")}
    assignment = json.loads((out / "settings.json").read_text())["stage2_assignment"]
    _eval(out, stages=(1, "val"))
    assert {f.name: f.read_bytes() for f in out.glob("stage2*")} == stage2  # kept, not rerun
    assert (out / "stage1.md").is_file() and (out / "val.md").is_file()
    settings = json.loads((out / "settings.json").read_text())
    assert settings["stages"] == [1, 2, "val"] and settings["stage2_assignment"] == assignment
    assert settings["val_assignment"]


def test_same_base_name_in_two_folders_is_refused(tmp_path: Path, mine: Path, stub):
    other = tmp_path / "b" / "mine"
    shutil.copytree(mine, other)
    assert R.output_name("zero", "mujoco", mine) == R.output_name("zero", "mujoco", other)
    out = tmp_path / "res" / R.output_name("zero", "mujoco", mine)
    _eval(out, patterns=mine)
    with pytest.raises(R.EvalFolderError, match="patterns") as info:
        _eval(out, patterns=other)
    assert str(other.resolve()) in str(info.value)


def test_same_settings_replace_and_force_replaces_without_leftovers(tmp_path: Path, stub):
    out = tmp_path / "out"
    _eval(out, stages=(1, 2))
    (out / "notes.txt").write_text("mine")
    _eval(out, stages=(1, 2))  # the same settings: reproducible, replaced
    assert len(stub) == 4
    _eval(out, stages=(1,), force=True)
    assert not list(out.glob("stage2*")) and (out / "stage1.md").is_file()
    assert json.loads((out / "settings.json").read_text())["stages"] == [1]
    assert (out / "notes.txt").read_text() == "mine"  # not an evaluation's file: left alone


def test_results_without_settings_or_from_before_timing(tmp_path: Path, stub):
    out = tmp_path / "out"
    _eval(out)
    settings = json.loads((out / "settings.json").read_text())
    del settings["timing"]  # written before --timing existed: the rank assignment
    (out / "settings.json").write_text(json.dumps(settings))
    _eval(out)
    (out / "settings.json").unlink()
    with pytest.raises(R.EvalFolderError, match="without settings.json"):
        _eval(out)


def test_cli_refuses_names_the_settings_and_force_replaces(tmp_path: Path, stub, capsys):
    args = ["evaluate", "--out", str(tmp_path), "--controller", "zero", "--engine", "mujoco", "--stage", "2",
            "--repetitions", "1"]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "| stage | episodes | failures | hip | knee | ankle |" in out
    assert f"stage 2: {tmp_path / 'zero-mujoco' / 'stage2.md'}" in out
    assert cli.main([*args[:-1], "2"]) == 2
    err = capsys.readouterr().err
    assert "repetitions: 1 -> 2" in err and "--force" in err and "Traceback" not in err
    assert cli.main([*args[:-1], "2", "--force"]) == 0
    assert cli.main([*args, "--timing", "own"]) == 2
    assert "timing: 'assigned' -> 'own'" in capsys.readouterr().err


def test_mjx_evaluation_says_it_compiles_before_the_first_rollout(tmp_path: Path, stub, monkeypatch):
    stream = io.StringIO()
    seen: list[str] = []
    inner = R._rollout

    def spy(*args, **kwargs):
        seen.append(stream.getvalue())
        return inner(*args, **kwargs)

    monkeypatch.setattr(R, "_rollout", spy)
    _eval(tmp_path / "out", stages=(1, 2), engine="mjx", stream=stream)
    assert seen[0].count("compiling the evaluation (about a minute)") == 1
    assert stream.getvalue().count("compiling the evaluation") == 1
    assert "stage 1: 5/5 episodes" in stream.getvalue() and "stage 2: 14/14 episodes" in stream.getvalue()


def test_batch_progress_lines_off_a_terminal_and_a_bar_on_one():
    lines = io.StringIO()
    p = R.BatchProgress(400, "stage 1", lines)
    p(200, 400)
    p(400, 400)
    p.close()
    assert lines.getvalue() == "stage 1: 200/400 episodes\nstage 1: 400/400 episodes\n"

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    term = Terminal()
    bar = R.BatchProgress(400, "stage 1", term)
    bar(200, 400)
    bar(400, 400)
    bar.close()
    assert bar.bar is not None and bar.bar.n == 400 and "400/400" in term.getvalue()


def test_format_summary_has_the_per_joint_table_and_markdown_paths():
    overall = [{"joint": j, "mae_deg_mean": m, "mae_deg_sd": 0.5, "episodes": 400}
               for j, m in zip(JOINTS, (2.0, 3.25, 1.5))]
    text = R.format_summary({"out_dir": "res", "stages": {
        1: {"overall": overall, "episodes": 400, "failures": 0, "markdown": "res/stage1.md", "wall_s": 61.0},
        2: {"overall": overall, "episodes": 1120, "failures": 2, "markdown": "res/stage2.md", "wall_s": 90.0}}})
    assert "| 1 | 400 | 0 | 2.00 ± 0.50 | 3.25 ± 0.50 | 1.50 ± 0.50 |" in text
    assert "| 2 | 1120 | 2 |" in text and "stage 1: res/stage1.md (61 s)" in text and "stage 2: res/stage2.md" in text


def test_train_evaluate_prints_the_result_table(tmp_path: Path, monkeypatch, capsys):
    from exojax.pipeline import export, run_folder_train

    run_dir = tmp_path / "run"
    summary = {"out_dir": str(run_dir / "eval" / "policy"), "stages": {1: {
        "overall": [{"joint": j, "mae_deg_mean": 1.0, "mae_deg_sd": 0.25, "episodes": 2} for j in JOINTS],
        "episodes": 2, "failures": 0, "markdown": str(run_dir / "eval" / "policy" / "stage1.md"), "wall_s": 5.0}}}
    monkeypatch.setattr(run_folder_train, "train_run_folder", lambda run_dir, cfg, **kw: run_folder_train.AttemptResult(
        run_dir, True, 800, 800, 4, 1.0, 1.0))
    monkeypatch.setattr(export, "load_evaluate_run", lambda: lambda *a, **kw: summary)
    tiny = Path(__file__).resolve().parents[1] / "experiments" / "tiny.toml"
    assert cli.main(["train", "--config", str(tiny), "--out", str(run_dir), "--evaluate"]) == 0
    out = capsys.readouterr().out
    assert "| 1 | 2 | 0 | 1.00 ± 0.25 | 1.00 ± 0.25 | 1.00 ± 0.25 |" in out
    assert f"stage 1: {run_dir / 'eval' / 'policy' / 'stage1.md'}" in out


def test_a_run_folder_can_be_evaluated_into_another_out(tmp_path: Path, stub, capsys):
    from exojax.experiment import EvalConfig, ExperimentConfig, save_resolved

    run = tmp_path / "run"
    run.mkdir()
    save_resolved(ExperimentConfig(eval=EvalConfig(repetitions=1, scales=(1.0,))), run / "config.toml")
    args = ["evaluate", str(run), "--controller", "zero", "--engine", "mujoco", "--stage", "1"]
    assert cli.main([*args, "--out", str(tmp_path / "elsewhere")]) == 0
    assert (tmp_path / "elsewhere" / "zero-mujoco" / "stage1.md").is_file() and not (run / "eval").exists()
    assert str(tmp_path / "elsewhere" / "zero-mujoco" / "stage1.md") in capsys.readouterr().out


def test_validation_stage_runs_stage2s_protocol_on_the_validation_set(tmp_path: Path, stub, capsys):
    out = tmp_path / "out"
    summary, log = _eval(out, stages=(2, "val"))
    assert [len(c["patterns"]) for c in stub] == [14, 8]
    validation, desired = gait.load_set("validation"), gait.load_set("desired")
    assert [p.name for p in stub[1]["patterns"]] == validation.names
    class_time = {p.speed_class: p.stride_time_s for p in desired if p.statistic == "mean"}
    assert all(p.stride_time_s == class_time[p.speed_class] for p in stub[1]["patterns"])  # Stage 2's timing
    assert {p.speed_class for p in stub[1]["patterns"]} == set(class_time)
    assert "stage val timing: assigned" in log and "scone_norm_natural -> " in log
    for name in ("overall", "by_speed", "by_subject", "by_scale", "by_baseline_scale", "episodes"):
        assert (out / f"val_{name}.csv").is_file(), name
    md = (out / "val.md").read_text()
    assert md.startswith("# Validation (sources in neither Stage 1 nor Stage 2)") and "### Pattern timing" in md
    settings = json.loads((out / "settings.json").read_text())
    assert settings["stages"] == [2, "val"] and settings["validation_set"] == "validation"
    assert [r["pattern"] for r in settings["val_assignment"]] == validation.names
    assert len(settings["stage2_assignment"]) == 14
    assert set(summary["stages"]) == {2, "val"} and summary["stages"]["val"]["episodes"] == 8
    # the same folder with only stage 2 again: other settings, refused; --force leaves no val_* behind
    _eval(out, stages=(2,))  # the same settings: stage 2 rerun, the validation tables kept
    assert (out / "val.md").is_file() and json.loads((out / "settings.json").read_text())["stages"] == [2, "val"]
    _eval(out, stages=(2,), force=True)
    assert not list(out.glob("val*")) and (out / "stage2.md").is_file()
    # the CLI: --stage val, and lists
    args = ["evaluate", "--out", str(tmp_path / "cli"), "--controller", "zero", "--engine", "mujoco", "--repetitions",
            "1"]
    assert cli.main([*args, "--stage", "1,val"]) == 0
    assert f"stage val: {tmp_path / 'cli' / 'zero-mujoco' / 'val.md'}" in capsys.readouterr().out
    assert cli.main([*args, "--stage", "3"]) == 2
    assert "--stage '3'" in capsys.readouterr().err


def test_validation_stage_refuses_a_patterns_folder_and_reads_older_settings(tmp_path: Path, mine: Path, stub):
    with pytest.raises(ValueError, match="validation stage always runs the configured validation set"):
        _eval(tmp_path / "refused", stages=("val",), patterns=mine)
    assert not stub and not (tmp_path / "refused").exists()
    out = tmp_path / "out"
    _eval(out)
    settings = json.loads((out / "settings.json").read_text())
    del settings["validation_set"]  # written before the validation stage existed: the shipped set
    (out / "settings.json").write_text(json.dumps(settings))
    _eval(out)
    with pytest.raises(R.EvalFolderError, match="validation_set"):
        _eval(out, validation_set=str(mine))


def test_interaction_table_with_both_legs_actuated():
    """With both legs actuated the other leg's rows have the user's columns as NaN (its user torque is not
    recorded), so every row has the same columns and the Markdown and CSV writers take them."""
    import math

    from exojax.eval import tables
    from exojax.eval.run import _interaction_table

    joints = ("hip", "knee", "ankle", "hip_other", "knee_other", "ankle_other")
    episodes = []
    for k in range(2):
        e = {}
        for j in joints:
            e.update({f"exo_torque_{j}_mean_abs": 10.0 + k, f"exo_abs_work_{j}_j": 2.0, f"exo_work_{j}_j": -1.0})
            if not j.endswith("_other"):
                e.update({f"user_torque_{j}_mean_abs": 4.0 + 2 * k, f"user_abs_work_{j}_j": 3.0,
                          f"user_work_{j}_j": 1.0})
        episodes.append(e)
    rows = _interaction_table(episodes, joints)
    assert [r["joint"] for r in rows] == list(joints)
    assert all(list(r) == list(rows[0]) for r in rows)
    assert rows[0]["exo_abs_torque_nm"] == 10.5 and rows[0]["user_abs_torque_nm"] == 5.0
    assert math.isnan(rows[3]["user_abs_torque_nm"]) and rows[3]["exo_abs_torque_nm"] == 10.5
    assert "| hip_other | 10.50 | 2.00 | -1.00 | nan | nan | nan |" in tables.markdown(rows)
