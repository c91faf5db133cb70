"""`exojax train / export / sweep / render` end to end on experiments/tiny.toml (the real exo env, light model).

MJX compiles dominate (tens of seconds each), so the module trains the tiny run twice and
shares both folders: one uninterrupted run, one stopped after 2 of 4 chunks, "crashed"
(its newest checkpoint deleted, as if the process died before writing it) and resumed.
The rest (refusals, export, numpy policy, TensorBoard events of the resumed run, which trains with
train.tensorboard on, and the rendered gait cycle) reuse these folders.
"""

from __future__ import annotations

import dataclasses

import json
import math
import os
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest
import tensorboardX  # noqa: F401  (a dev dependency: the TensorBoard checks run everywhere)

from exojax import __version__, cli
from exojax import policy as np_policy
from exojax import policy_write
from exojax.experiment import load_experiment, make_env
from exojax.pipeline import metrics as mlib
from exojax.pipeline import policy_io, runs
from eval_helpers import checkpoint_arrays

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "experiments" / "tiny.toml"
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "elapsed_s", "compile_s")


def _train(*args: str) -> int:
    return cli.main(["train", *args, "--progress", "lines"]) if "--resume" not in args else cli.main(["train", *args])


def _as_older_run_json(folder: Path) -> None:
    """Rewrite run.json as older exojax versions wrote it: the list of attempts under the key "sessions"."""
    path = folder / runs.RUN_JSON
    info = json.loads(path.read_text())
    path.write_text(json.dumps({("sessions" if k == runs.ATTEMPTS else k): v for k, v in info.items()}, indent=2))


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("pipeline")


@pytest.fixture(scope="module")
def full_run(root: Path) -> Path:
    out = root / "full"
    assert _train("--config", str(TINY), "--out", str(out)) == 0
    return out


@pytest.fixture(scope="module")
def resumed_run(root: Path, full_run: Path) -> dict:
    out = root / "interrupted"
    # With TensorBoard on (it changes nothing in the training: the resume test below still holds bitwise).
    assert _train("--config", str(TINY), "--out", str(out), "--stop-after", "2", "--set", "train.tensorboard=true") == 0
    ck = out / runs.CHECKPOINTS
    steps_before = sorted(int(p.name) for p in ck.iterdir() if p.name.isdigit())
    rows_before = runs.read_csv(out / runs.METRICS)
    status_before = runs.read_run_json(out)["status"]
    shutil.rmtree(ck / str(max(steps_before)))  # the crash: chunk 2's row was written, its checkpoint not
    _as_older_run_json(out)
    assert cli.main(["train", "--resume", str(out)]) == 0
    return {"dir": out, "steps_before": steps_before, "rows_before": rows_before, "status_before": status_before}


def test_help_lists_pipeline_commands(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    for name in ("train", "export", "sweep"):
        assert name in text


def test_train_writes_run_folder(full_run: Path):
    cfg = load_experiment(TINY).replace(exojax_version=__version__)
    assert runs.read_config(full_run) == cfg  # resolved config, reloads to the same ExperimentConfig
    text = (full_run / runs.CONFIG).read_text()
    assert "config_version = 1" in text and f'exojax_version = "{__version__}"' in text
    with (full_run / runs.METRICS).open() as fh:
        header = fh.readline().strip().split(",")
    assert header == mlib.columns(["hip", "knee", "ankle"])
    rows = runs.read_csv(full_run / runs.METRICS)
    assert [int(r["env_steps"]) for r in rows] == [200, 400, 600, 800]  # 4 chunks x 50 iterations x 4 envs
    assert [int(r["chunk"]) for r in rows] == [1, 2, 3, 4]
    assert float(rows[0]["compile_s"]) > 0 and all(r["compile_s"] == "" for r in rows[1:])
    assert all(float(r["env_steps_per_s"]) > 0 and float(r["utd"]) == 0.5 for r in rows)
    assert int(rows[-1]["updates"]) == (200 - 64 // 4 + 1) * 2  # updates start once warm-up (64 steps) is full
    done = [r for r in rows if int(r["episodes"]) > 0]
    assert done, "no episode finished in 800 env steps"
    for r in done:  # episode-mean tracking error of the env, in degrees
        for j in ("hip", "knee", "ankle"):
            assert 0.0 < float(r[f"mae_{j}_deg"]) < 180.0
        assert math.isfinite(float(r["episode_return"])) and float(r["episode_return"]) < 0
    assert max(float(r["mae_hip_deg"]) for r in done) > 3.2  # degrees, not radians
    assert int(rows[-1]["episodes_total"]) == sum(int(r["episodes"]) for r in rows)
    log = (full_run / runs.LOG).read_text()
    assert "compiled:" in log and "env steps/s" in log and "policy written" in log
    info = runs.read_run_json(full_run)
    assert info["status"] == "complete" and info["devices"] == jax.device_count()
    assert info["attempts"][0]["chunk_compile_s"] > 0
    attempt = info["attempts"][0]  # CPU over wall of the training chunks: some, and no more than every core
    assert 0 < attempt["train_cpu_s"] and 0 < attempt["train_cpu_pct"] <= 100 * (os.cpu_count() or 1) + 5
    assert attempt["train_cpu_pct"] == pytest.approx(100 * attempt["train_cpu_s"] / attempt["train_s"], abs=1.0)
    assert "CPU " in log
    from exojax.agents import ddpg

    assert ddpg.latest_step(full_run / runs.CHECKPOINTS) == 200
    assert (full_run / "policy" / "actor.npz").is_file() and (full_run / "policy" / "manifest.json").is_file()
    assert not (full_run / runs.LOCK).exists()


def test_resume_equals_uninterrupted_bitwise(full_run: Path, resumed_run: dict):
    out = resumed_run["dir"]
    assert resumed_run["steps_before"] == [50, 100] and resumed_run["status_before"] == "stopped"
    assert len(resumed_run["rows_before"]) == 2
    a, b = checkpoint_arrays(full_run), checkpoint_arrays(out)
    assert len(a) == len(b) and all(x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))
    assert policy_write.same(full_run / "policy", out / "policy")
    ra, rb = runs.read_csv(full_run / runs.METRICS), runs.read_csv(out / runs.METRICS)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert strip(ra) == strip(rb)  # chunk 2's orphan row was dropped and recomputed identically
    info = runs.read_run_json(out)
    assert [s["resumed"] for s in info["attempts"]] == [False, True] and info["status"] == "complete"
    assert "resumed from checkpoint" in (out / runs.LOG).read_text()
    # the run.json of an older version (the fixture's) is resumed, and written back with the new key only
    assert "sessions" not in json.loads((out / runs.RUN_JSON).read_text())


def test_an_older_run_json_gives_its_attempts_under_the_new_key(tmp_path: Path):
    attempts = [{"started": "2024-01-01 00:00:00", "resumed": False, "status": "complete", "train_s": 2.5}]
    runs.write_run_json(tmp_path, {"status": "complete", runs.ATTEMPTS: attempts, "devices": 2})
    _as_older_run_json(tmp_path)
    assert list(runs.read_run_json(tmp_path)) == ["status", runs.ATTEMPTS, "devices"]  # same place
    assert runs.read_run_json(tmp_path)[runs.ATTEMPTS] == attempts
    (tmp_path / runs.RUN_JSON).write_text(json.dumps({"sessions": [], runs.ATTEMPTS: attempts}))
    assert runs.read_run_json(tmp_path)[runs.ATTEMPTS] == attempts  # the new key wins where both are


def test_tensorboard_events_equal_metrics_after_a_crash_and_resume(resumed_run: dict):
    from exojax.pipeline import tensorboard as tb

    out = resumed_run["dir"]
    assert runs.read_config(out).train.tensorboard
    rows = runs.read_csv(out / runs.METRICS)
    events = tb.read_scalars(out / tb.FOLDER)
    steps = [int(r["env_steps"]) for r in rows]
    assert steps == [200, 400, 600, 800]
    # Chunk 2 was logged before the crash and again after the resume: the events hold it once.
    for tag in ("critic_loss", "actor_loss", "episode_return", "mae_hip_deg", "mae_knee_deg", "mae_ankle_deg",
                "env_steps_per_s", "updates", "utd"):
        want = [(int(r["env_steps"]), float(np.float32(float(r[tag])))) for r in rows
                if r[tag] != "" and math.isfinite(float(r[tag]))]
        assert want and events[tag] == want, tag
    numeric = {k for r in rows for k, v in r.items() if k != "env_steps" and v != "" and math.isfinite(float(v))}
    assert set(events) == numeric  # every column a row has, none made up
    assert [step for step, _ in events["compile_s"]] == [200, 400]  # the first row of each training attempt


def test_refuses_to_overwrite(full_run: Path, root: Path, capsys):
    before = (full_run / runs.CONFIG).read_text()
    assert _train("--config", str(TINY), "--set", "agent.actor_lr=3e-4", "--out", str(full_run)) == 2
    err = capsys.readouterr().err
    assert "different run" in err and "agent.actor_lr: 0.001 -> 0.0003" in err and str(full_run) in err
    assert (full_run / runs.CONFIG).read_text() == before
    odd = root / "odd"
    assert _train("--config", str(TINY), "--set", "agent.num_envs=3", "--out", str(odd)) == 2
    assert "agent.num_envs = 3 must be a multiple of the 2 XLA devices" in capsys.readouterr().err
    assert not odd.exists()  # refused before any folder is made
    other = root / "other"
    other.mkdir()
    (other / "data.csv").write_text("x\n")
    assert _train("--config", str(TINY), "--out", str(other)) == 2
    assert "not empty and holds no exojax run" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["data.csv"]


def test_resume_refuses_missing_corrupt_and_other_version(full_run: Path, root: Path, capsys):
    empty = root / "no-ckpt"
    empty.mkdir()
    shutil.copy(full_run / runs.CONFIG, empty / runs.CONFIG)
    assert cli.main(["train", "--resume", str(empty)]) == 2
    err = capsys.readouterr().err
    assert "no checkpoint in" in err and str(empty / runs.CHECKPOINTS) in err

    assert cli.main(["train", "--resume", str(root / "absent")]) == 2
    assert "does not exist" in capsys.readouterr().err

    old = root / "old-version"
    old.mkdir()
    text = (full_run / runs.CONFIG).read_text()
    (old / runs.CONFIG).write_text(text.replace("config_version = 1", "config_version = 2"))
    assert cli.main(["train", "--resume", str(old)]) == 2
    err = capsys.readouterr().err
    assert "config_version = 2" in err and str(old / runs.CONFIG) in err
    (old / runs.CONFIG).write_text(text.replace(f'exojax_version = "{__version__}"', 'exojax_version = "0.0.1"'))
    assert cli.main(["train", "--resume", str(old)]) == 2
    assert "written by exojax 0.0.1" in capsys.readouterr().err

    bad = root / "corrupt"
    shutil.copytree(full_run, bad)
    step_dirs = [p for p in (bad / runs.CHECKPOINTS).iterdir() if p.name.isdigit()]
    for step_dir in step_dirs:  # a damaged newest step alone falls back to an older one
        for f in (step_dir / "state").rglob("*"):
            if f.is_file() and f.stat().st_size > 0 and "metadata" not in f.name:
                f.write_bytes(b"\0" * 7)
    assert cli.main(["train", "--resume", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "no intact checkpoint" in err and all(str(d) in err for d in step_dirs)
    assert "Event loop is closed" not in err


def test_export_numpy_policy_matches_jax(full_run: Path, root: Path, capsys):
    from exojax.agents import ddpg

    assert cli.main(["export", str(full_run)]) == 0
    assert "policy unchanged" in capsys.readouterr().out  # the end-of-training export is up to date
    cfg = runs.read_config(full_run)
    env = make_env(cfg.env)
    params, step, env_steps = policy_io.restore_params(cfg, env, full_run / runs.CHECKPOINTS)
    assert (step, env_steps) == (200, 800)
    pol = np_policy.load(full_run / "policy")
    man = pol.manifest
    assert man["action_names"] == ["exo_hip_r", "exo_knee_r", "exo_ankle_r"] == pol.action_names
    assert man["torque_limit_nm"] == 220.0 and pol.action_scale.tolist() == [220.0] * 3
    assert man["observation_layout"] == env.observation_layout and len(man["observation_layout"]) == pol.obs_size
    assert man["env"]["model"]["pelvis"] == "fixed" and man["checkpoint"] == {"iteration": 200, "env_steps": 800,
                                                                         "actor": "online"}
    obs = np.random.default_rng(0).normal(size=(64, pol.obs_size)).astype(np.float32)
    jax_act = np.asarray(ddpg.make_policy(params, cfg.agent)(obs))
    np.testing.assert_allclose(pol(obs), jax_act, atol=2e-6)
    assert np.abs(jax_act).max() <= 1.0

    # a different export is never silently replaced
    man_path = full_run / "policy" / "manifest.json"
    doctored = json.loads(man_path.read_text())
    doctored["torque_limit_nm"] = 1.0
    man_path.write_text(json.dumps(doctored))
    assert cli.main(["export", str(full_run)]) == 2
    assert "--force" in capsys.readouterr().err
    assert json.loads(man_path.read_text())["torque_limit_nm"] == 1.0
    assert cli.main(["export", str(full_run), "--force"]) == 0
    assert "policy replaced" in capsys.readouterr().out
    assert cli.main(["export", str(full_run), "--out", str(root / "exported")]) == 0
    assert policy_write.same(full_run / "policy", root / "exported")

    # train.export_actor = "target" exports the Polyak-averaged actor instead
    target_cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, export_actor="target"))
    policy_io.export_params(params, target_cfg, env, root / "exported_target", step=step, env_steps=env_steps)
    target = np_policy.load(root / "exported_target")
    assert target.manifest["checkpoint"]["actor"] == "target"
    want = np.asarray(ddpg.make_policy(params.replace(actor=params.target_actor), cfg.agent)(obs))
    np.testing.assert_allclose(target(obs), want, atol=2e-6)
    assert not np.allclose(target(obs), pol(obs), atol=1e-4)  # the target lags the online actor (tau 0.001)


def test_export_engine_mujoco_runs_sim_to_sim_check(full_run: Path, capsys):
    assert cli.main(["export", str(full_run), "--engine", "mujoco"]) == 0
    out = capsys.readouterr().out
    assert "policy unchanged" in out and "evaluated" in out and "stage 1" in out
    rows = runs.read_csv(full_run / "eval" / "policy-mujoco" / "stage1_overall.csv")
    assert [r["joint"] for r in rows] == ["hip", "knee", "ankle"]
    assert all(math.isfinite(float(r["mae_deg_mean"])) for r in rows)
    assert int(rows[0]["episodes"]) == 5 * 2  # 5 speed classes x tiny.toml's 2 scales x 1 repetition


def test_sweep_rejects_structural_grid_keys(capsys):
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--grid", "agent.batch_size=8,16"]) == 2
    err = capsys.readouterr().err
    assert "agent.batch_size is not sweepable" in err and "agent.actor_lr" in err


@pytest.mark.slow
def test_sweep_members_and_summary(root: Path):
    out = root / "sweep"
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "0-1", "--grid", "agent.actor_lr=1e-3,3e-4",
                     "--out", str(out), "--progress", "lines", "--ensemble", "--set", "train.tensorboard=true"]) == 0
    meta = runs.read_run_json(out)
    assert meta["status"] == "complete" and len(meta["members"]) == 4
    for k, m in enumerate(meta["members"]):
        d = out / "members" / str(k)
        cfg = runs.read_config(d)
        assert cfg.seed == m["seed"] and cfg.agent.actor_lr == m["hparams"]["actor_lr"]
        rows = runs.read_csv(d / runs.METRICS)
        assert [int(r["env_steps"]) for r in rows] == [200, 400, 600, 800]
        assert np_policy.load(d / "policy").action_names == ["exo_hip_r", "exo_knee_r", "exo_ankle_r"]
        from exojax.pipeline import tensorboard as tbm  # each member's own event files, equal to its metrics.csv

        events = tbm.read_scalars(d / tbm.FOLDER)
        assert events["critic_loss"] == [(int(r["env_steps"]), float(np.float32(float(r["critic_loss"]))))
                                         for r in rows]
    summary = runs.read_csv(out / "summary.csv")
    train_rows = [r for r in summary if r["source"] == "train"]
    assert len(train_rows) == 2 * 3 and all(r["seeds"] in ("1", "2") for r in train_rows)
    assert "± " in (out / "summary.md").read_text()
    # seed 0 with lr 1e-3 in the sweep trains the same run as `exojax train` alone (up to float rounding)
    assert len(runs.read_csv(out / "members.csv")) == 4
    ens = np_policy.load(out / "ensemble" / "policy")
    assert len(ens.members) == 4
    ens_rows = [r for r in summary if r["source"] == "ensemble_stage1"]
    assert [r["joint"] for r in ens_rows] == ["hip", "knee", "ankle"] and all(r["seeds"] == "4" for r in ens_rows)
    assert (out / "ensemble" / "eval" / "policy" / "stage1_overall.csv").is_file()


# --- exojax render on the trained tiny run ------------------------------------------------------

@pytest.fixture(scope="module")
def cycle(full_run: Path):
    from exojax.eval import render

    return render.tracked_cycle(full_run, stage=1, scale=1.0)


def _segment_angles_deg(points: np.ndarray) -> np.ndarray:
    """(T, 5, 2) hip, knee, ankle, heel, toe (x forward, z up) -> (T, 3) hip / knee / ankle flexion, deg
    (fixed pelvis: the hip angle is the thigh's from straight down)."""
    phi = lambda v: np.degrees(np.arctan2(v[..., 0], -v[..., 1]))  # noqa: E731  from straight down, forward +
    thigh, shank = phi(points[:, 1] - points[:, 0]), phi(points[:, 2] - points[:, 1])
    foot = phi(points[:, 4] - points[:, 3])  # heel -> toe: horizontal forward (90 deg) at a neutral ankle
    wrap = lambda a: (a + 180.0) % 360.0 - 180.0  # noqa: E731  differences of arctan2 angles into [-180, 180)
    return np.stack([thigh, wrap(thigh - shank), wrap(foot - 90.0 - shank)], axis=1)


def test_render_cycle_is_one_protocol_episode_and_its_skeletons_are_the_angles(cycle, full_run: Path):
    from exojax.eval import render

    cfg = runs.read_config(full_run)
    e = cycle.episode
    assert (e["pattern"], e["scale"], e["repetition"]) == ("very_slow_mean", 1.0, 0) and e["failure"] == 0
    assert e["episode_index"] == 1  # tiny.toml's protocol: scales 0.8, 1.0 x 1 repetition per pattern
    n = len(cycle.qpos)
    assert n == int(e["length"]) + 1 == round(1.4069 / 0.01) + 1  # one gait cycle of very_slow_mean, from the reset
    err = np.abs(cycle.angle_deg - cycle.goal_deg)[1:]  # the per-step errors the episode's MAE averages
    for k, j in enumerate(("hip", "knee", "ankle")):
        assert e[f"mae_{j}_deg"] == pytest.approx(err[:, k].mean(), abs=1e-3)
    side = cfg.env.affected_side
    actual = render.skeleton(cycle.model, cycle.qpos)[side]
    ghost = render.skeleton(cycle.model, cycle.ghost_qpos)[side]
    np.testing.assert_allclose(_segment_angles_deg(actual), cycle.angle_deg, atol=2e-3)
    np.testing.assert_allclose(_segment_angles_deg(ghost), cycle.goal_deg, atol=2e-3)  # the ghost is the goal
    assert np.abs(cycle.angle_deg - cycle.goal_deg).max() > 0.1  # so the two poses are told apart


def test_render_writes_gif_and_mujoco_frames_or_says_why_not(cycle, tmp_path: Path, capsys, monkeypatch):
    from PIL import Image

    from exojax.eval import render

    info = render.write(cycle, tmp_path / "gait.gif", renderer="stick")
    assert "render: matplotlib stick figure" in capsys.readouterr().err
    with Image.open(tmp_path / "gait.gif") as im:
        assert im.size == render.SIZE and im.n_frames == info["frames"] == len(render.video_steps(len(cycle.qpos)))
        assert im.info["duration"] == 1000 // render.FPS
    from matplotlib import animation

    if animation.FFMpegWriter.isAvailable():  # else an .mp4 is refused (test_cli.py)
        assert render.write(cycle, tmp_path / "gait.mp4", renderer="stick")["frames"] == info["frames"]
        assert (tmp_path / "gait.mp4").stat().st_size > 10_000
    steps = np.array([0, len(cycle.qpos) // 2])
    frames, how = render.mujoco_frames(cycle, steps)
    if frames is not None:  # an OpenGL context (EGL / OSMesa) works here: MuJoCo's own pictures
        assert frames.shape == (2, render.SIZE[1], render.SIZE[0], 3) and frames.dtype == np.uint8
        r, g, b = (frames[..., i].astype(int) for i in range(3))
        assert ((g > r + 40) & (g > b + 40)).sum() > 500  # the green ghost leg is drawn
    # Without a working context the command falls back to the stick figure and says why.
    monkeypatch.setenv("MUJOCO_GL", "no-such-gl")
    none, why = render.mujoco_frames(cycle, steps)
    assert none is None and "no-such-gl" in why
    render.write(cycle, tmp_path / "strip.png", renderer="auto", frames=3)
    err = capsys.readouterr().err
    assert "render: matplotlib stick figure (mujoco.Renderer: no-such-gl" in err
    with pytest.raises(ValueError, match="--renderer mujoco: no OpenGL context"):
        render.write(cycle, tmp_path / "strip2.png", renderer="mujoco", frames=3)
    if frames is None:
        pytest.skip(f"no OpenGL context for mujoco.Renderer here ({how}): its frames were not checked")


def test_render_cli_writes_a_strip_and_refuses_to_overwrite(full_run: Path, tmp_path: Path, capsys):
    from PIL import Image

    out = tmp_path / "strip.png"
    out.write_bytes(b"mine")
    args = ["render", str(full_run), "--out", str(out), "--frames", "5", "--scale", "1"]
    assert cli.main(args) == 2
    assert "exists: pass --force" in capsys.readouterr().err and out.read_bytes() == b"mine"
    assert cli.main([*args, "--force"]) == 0
    cap = capsys.readouterr()
    assert "render: " in cap.err and ("mujoco.Renderer (MUJOCO_GL=" in cap.err or "stick figure" in cap.err)
    assert f"wrote {out} (5 frames): Stage 1 episode 1 (very_slow_mean x1" in cap.out
    assert "MAE hip / knee / ankle" in cap.out
    with Image.open(out) as im:
        assert im.size[0] == round(2.2 * 5 * 110)  # five panels
