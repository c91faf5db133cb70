"""`exojax ensemble`: the mean of several runs' actions, in the numpy loader and the JAX
controller alike, and the refusals that keep a user's folders intact.

No training and no physics: member runs are written by hand (a resolved config and a policy
folder with random weights, the documented export format).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from exojax import cli
from exojax import policy as policy_lib
from exojax.eval import controllers
from exojax.experiment import ExperimentConfig, make_env, save_resolved
from exojax.pipeline import ensemble, runs

CFG = ExperimentConfig()


@pytest.fixture(scope="module")
def env():
    return make_env(CFG.env)


def _write_run(folder: Path, env, cfg: ExperimentConfig, seed: int) -> Path:
    """A run folder as `exojax train` leaves it, as far as an ensemble reads it."""
    rng = np.random.default_rng(seed)
    n = env.observation_size
    pol = folder / runs.POLICY
    pol.mkdir(parents=True)
    save_resolved(dataclasses.replace(cfg, seed=seed), folder / runs.CONFIG)
    sizes = [n, 16, 3]
    arrays = {}
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        arrays[f"layer_{i}_kernel"] = rng.normal(0, 0.5, (a, b)).astype(np.float32)
        arrays[f"layer_{i}_bias"] = rng.normal(0, 0.1, b).astype(np.float32)
    np.savez(pol / "actor.npz", **arrays, obs_mean=rng.normal(0, 0.1, n).astype(np.float32),
             obs_std=rng.uniform(0.5, 2.0, n).astype(np.float32))
    manifest = {"format": policy_lib.FORMAT, "version": 1,
                "network": {"obs_size": n, "action_size": 3, "n_layers": 2},
                "obs_normalization": {"enabled": True, "clip": 5.0},
                "action": {"scale": [220.0] * 3, "names": ["exo_hip_r", "exo_knee_r", "exo_ankle_r"], "unit": "N m"},
                "observation_layout": env.observation_layout, "checkpoint": {"iteration": 10 * seed}}
    (pol / "manifest.json").write_text(json.dumps(manifest))
    return folder


def _obs(env, n=32, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (n, env.observation_size)).astype(np.float32)


def test_mean_of_members_in_numpy_and_jax(env, tmp_path):
    members = [_write_run(tmp_path / f"run{s}", env, CFG, s) for s in (0, 1, 2)]
    assert ensemble.write_safely(members, tmp_path / "ens") == "written"
    obs = _obs(env)
    singles = [policy_lib.load(m / "policy")(obs) for m in members]
    ens = policy_lib.load(tmp_path / "ens" / "policy")
    assert isinstance(ens, policy_lib.Ensemble) and len(ens.members) == 3
    np.testing.assert_allclose(ens(obs), (singles[0] + singles[1] + singles[2]) / 3, atol=1e-12)
    np.testing.assert_allclose(ens.torque(obs), ens(obs) * 220.0, atol=1e-9)
    assert min(np.abs(ens(obs) - s).max() for s in singles) > 0.05  # it is not one of them
    ctrl = controllers.policy(env, tmp_path / "ens" / "policy")
    jax_act = np.stack([np.asarray(ctrl(jnp.asarray(o), None)) for o in obs])
    np.testing.assert_allclose(jax_act, ens(obs), atol=1e-5)
    # The folder is evaluable like a run: its config reads back as member 0's.
    cfg = runs.read_config(tmp_path / "ens")
    assert cfg.seed == 0 and cfg.env == CFG.env
    man = json.loads((tmp_path / "ens" / "policy" / "manifest.json").read_text())
    assert [s["seed"] for s in man["sources"]] == [0, 1, 2]
    assert [s["checkpoint"]["iteration"] for s in man["sources"]] == [0, 10, 20]


def test_sweep_folder_expands_to_its_members_in_order(env, tmp_path):
    sweep = tmp_path / "sweep"
    for i in (0, 1, 2, 10):  # numeric order: 10 comes last
        _write_run(sweep / "members" / str(i), env, CFG, i)
    got = ensemble.member_runs([sweep])
    assert [p.name for p in got] == ["0", "1", "2", "10"]
    assert ensemble.write_safely([sweep], tmp_path / "ens") == "written"
    assert len(policy_lib.load(tmp_path / "ens" / "policy").members) == 4


def test_refusals_keep_folders_intact(env, tmp_path):
    a, b = _write_run(tmp_path / "a", env, CFG, 0), _write_run(tmp_path / "b", env, CFG, 1)
    other = dataclasses.replace(CFG, env=dataclasses.replace(CFG.env, torque_limit=150.0))
    c = _write_run(tmp_path / "c", env, other, 2)
    with pytest.raises(ValueError, match=r"c/config.toml.*env.torque_limit"):
        ensemble.write_safely([a, c], tmp_path / "ens")
    with pytest.raises(ValueError, match="given twice"):
        ensemble.member_runs([a, tmp_path / "a"])
    with pytest.raises(ValueError, match="at least 2"):
        ensemble.member_runs([a])
    with pytest.raises(FileNotFoundError, match="missing"):
        ensemble.member_runs([a, tmp_path / "missing"])
    with pytest.raises(ValueError, match="member runs"):
        ensemble.write_safely([a, b], a)
    # --out holding a run: refused, even with --force; nothing there changes.
    before = sorted(p.read_bytes() for p in b.rglob("*") if p.is_file())
    a2 = _write_run(tmp_path / "a2", env, CFG, 5)
    with pytest.raises(FileExistsError, match="refusing"):
        ensemble.write_safely([a, a2], b)
    with pytest.raises(FileExistsError, match="not an ensemble"):
        ensemble.write_safely([a, a2], b, force=True)
    assert sorted(p.read_bytes() for p in b.rglob("*") if p.is_file()) == before
    # The same ensemble again: unchanged; another one: refused, then replaced with --force.
    out = tmp_path / "ens"
    assert ensemble.write_safely([a, b], out) == "written"
    (out / "eval").mkdir()
    assert ensemble.write_safely([a, b], out) == "unchanged"
    assert (out / "eval").is_dir()
    with pytest.raises(FileExistsError, match="--force"):
        ensemble.write_safely([a, a2], out)
    assert ensemble.write_safely([a, a2], out, force=True) == "replaced"
    assert not (out / "eval").exists()  # results of the old ensemble do not stay beside the new one
    assert [s["seed"] for s in json.loads((out / "policy" / "manifest.json").read_text())["sources"]] == [0, 5]


def test_broken_ensemble_manifest_names_the_file(env, tmp_path):
    a, b = _write_run(tmp_path / "a", env, CFG, 0), _write_run(tmp_path / "b", env, CFG, 1)
    ensemble.write_safely([a, b], tmp_path / "ens")
    man_path = tmp_path / "ens" / "policy" / "manifest.json"
    man = json.loads(man_path.read_text())
    man_path.write_text(json.dumps({**man, "members": []}))
    with pytest.raises(ValueError, match=r"ens/policy/manifest.json.*members"):
        policy_lib.load(tmp_path / "ens" / "policy")
    man_path.write_text(json.dumps({**man, "members": ["member_0", "member_9"]}))
    with pytest.raises(FileNotFoundError, match="member_9/manifest.json"):
        policy_lib.load(tmp_path / "ens" / "policy")
    # A member observing an entry that the widest member lacks cannot join.
    m1 = tmp_path / "ens" / "policy" / "member_1" / "manifest.json"
    man_path.write_text(json.dumps(man))
    mm = json.loads(m1.read_text())
    layout = [dict(e) for e in mm["observation_layout"]]
    layout[3]["name"] = "bogus.entry"
    m1.write_text(json.dumps({**mm, "observation_layout": layout}))
    with pytest.raises(ValueError, match=r"manifest.json: member 1's observation_layout has bogus.entry"):
        policy_lib.load(tmp_path / "ens" / "policy")


def _with_obs(cfg: ExperimentConfig, **obs) -> ExperimentConfig:
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, obs=dataclasses.replace(cfg.env.obs, **obs)))


def test_members_observing_nested_subsets(env, tmp_path):
    """A member without the gait phase reads its entries by name from the phase member's observation."""
    wide_cfg = _with_obs(CFG, phase=True)
    wide_env = make_env(wide_cfg.env)
    names = [e["name"] for e in wide_env.observation_layout]
    assert {"phase.sin", "phase.cos"} <= set(names) and len(names) == env.observation_size + 2
    narrow = _write_run(tmp_path / "narrow", env, CFG, 0)  # listed first: the config must still be the wide one
    wide = _write_run(tmp_path / "wide", wide_env, wide_cfg, 1)
    assert ensemble.write_safely([narrow, wide], tmp_path / "ens") == "written"
    ens = policy_lib.load(tmp_path / "ens" / "policy")
    assert ens.obs_size == wide_env.observation_size
    obs = _obs(wide_env)
    keep = [i for i, n in enumerate(names) if not n.startswith("phase.")]  # by hand: drop the phase columns
    want = (policy_lib.load(narrow / "policy")(obs[:, keep]) + policy_lib.load(wide / "policy")(obs)) / 2
    np.testing.assert_allclose(ens(obs), want, atol=1e-12)
    ctrl = controllers.policy(wide_env, tmp_path / "ens" / "policy")
    jax_act = np.stack([np.asarray(ctrl(jnp.asarray(o), None)) for o in obs])
    np.testing.assert_allclose(jax_act, want, atol=1e-5)
    assert runs.read_config(tmp_path / "ens").env == wide_cfg.env  # evaluated in the wide member's env
    man = json.loads((tmp_path / "ens" / "policy" / "manifest.json").read_text())
    assert man["observation_member"] == "member_1" and man["member_observations"]["member_0"] == keep
    with pytest.raises(ValueError, match="expects"):
        ens(obs[:, keep])  # the narrow observation is not the ensemble's
    with pytest.raises(ValueError, match="policy maps"):
        controllers.policy(env, tmp_path / "ens" / "policy")
    # Layouts that do not nest (phase in one, foot force in the other) are refused, nothing written.
    ff_cfg = _with_obs(CFG, foot_force=True)
    ff = _write_run(tmp_path / "ff", make_env(ff_cfg.env), ff_cfg, 2)
    with pytest.raises(ValueError, match="must nest"):
        ensemble.write_safely([wide, ff], tmp_path / "ens2")
    assert not (tmp_path / "ens2").exists()


def test_cli(env, tmp_path, capsys):
    a, b = _write_run(tmp_path / "a", env, CFG, 0), _write_run(tmp_path / "b", env, CFG, 1)
    assert cli.main(["ensemble", str(a), str(b), "--out", str(tmp_path / "ens")]) == 0
    assert "ensemble of 2 runs written" in capsys.readouterr().out
    assert cli.main(["ensemble", str(a), "--out", str(tmp_path / "ens2")]) == 2
    assert "at least 2" in capsys.readouterr().err


def test_sweep_ensemble_rows(env, tmp_path, capsys):
    """`exojax sweep --ensemble`: the members combined into DIR/ensemble, evaluated, summarised as one source."""
    from exojax.pipeline import sweep_ensemble, sweep_summary

    dirs = [_write_run(tmp_path / "sweep" / "members" / str(i), env, CFG, i) for i in range(3)]
    seen = []

    def fake_evaluate(folder, stages, controller, engine):  # evaluate_run's result shape
        seen.append((Path(folder), tuple(stages), controller, engine))
        return {"stages": {s: {"overall": [{"joint": j, "mae_deg_mean": 0.1 * s + k} for k, j in
                                           enumerate(("hip", "knee", "ankle"))]} for s in stages}}

    rows = sweep_ensemble.ensemble_rows(tmp_path / "sweep", dirs, (1, 2), fake_evaluate, ["actor_lr"], lambda msg: None)
    assert seen == [(tmp_path / "sweep" / "ensemble", (1, 2), "policy", "mjx")]
    assert len(policy_lib.load(tmp_path / "sweep" / "ensemble" / "policy").members) == 3
    assert [(r["source"], r["joint"], r["seeds"], r["actor_lr"]) for r in rows[:3]] == [
        ("ensemble_stage1", j, 3, "all") for j in ("hip", "knee", "ankle")]
    assert rows[5]["mae_deg_mean"] == pytest.approx(2.2)
    md = sweep_summary.summary_markdown(rows, ["actor_lr"], "t")
    assert "| all | ensemble_stage2 | 3 | 0.20 | 1.20 | 2.20 |" in md  # one policy: no SD
    tiny = Path(__file__).resolve().parents[1] / "experiments" / "tiny.toml"
    assert cli.main(["sweep", "--config", str(tiny), "--seeds", "0", "--ensemble", "--out", str(tmp_path / "s1")]) == 2
    assert "--ensemble needs at least 2 members" in capsys.readouterr().err and not (tmp_path / "s1").exists()
