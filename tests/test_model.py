"""Physics checks of the human + exoskeleton model (native MuJoCo; one MJX compile)."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from exojax.sim import muscles as musc
from exojax.sim.model import (
    JOINTS,
    SIDES,
    ModelConfig,
    build_model,
    exo_parts,
    foot_vertical_force,
    foot_vertical_force_native,
    human_parts,
)

GAIT2392_HUMAN = 75.1646  # kg: pelvis + torso + 2 x (femur + tibia + talus + calcn + toes)


@pytest.fixture(scope="module")
def default():
    return build_model(ModelConfig())


@pytest.fixture(scope="module")
def fixed():
    return build_model(ModelConfig(pelvis="fixed"))


def test_masses_match_reference(default):
    cfg = default.cfg
    exo_total = cfg.exo_masses[0] + 2 * sum(cfg.exo_masses[1:])
    assert default.total_mass == pytest.approx(GAIT2392_HUMAN + exo_total, rel=0.01)
    assert exo_total == pytest.approx(12.2)
    reference = {  # Gait2392 segment masses + the documented exo link masses
        "pelvis": 11.777 + 34.2366 + 4.0,
        "thigh": 9.3014 + 2.0,
        "shank": 3.7075 + 1.5,
        "foot": 0.1 + 1.25 + 0.2166 + 0.6,
    }
    for body, mass in default.segment_masses.items():
        assert mass == pytest.approx(reference[body.split("_")[0]], rel=0.01), body
    assert default.body_weight == pytest.approx(default.total_mass * 9.81)


def test_merged_inertia_parallel_axis():
    """HAT inertia about its COM: each part's own inertia plus m d^2 about the pitch axis."""
    from exojax.sim.inertia import combine

    parts = human_parts("pelvis")
    mass, com, inertia = combine(parts)
    iyy = sum(p.inertia[1] + p.mass * ((p.com[0] - com[0]) ** 2 + (p.com[2] - com[2]) ** 2) for p in parts)
    assert mass == pytest.approx(46.0136)
    assert inertia[1, 1] == pytest.approx(iyy)
    assert inertia[0, 2] != 0.0  # torso COM is behind and above the pelvis COM: product of inertia
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    # the foot merges talus + calcn + toes (1.5666 kg) + footplate
    assert sum(p.mass for p in human_parts("foot")) == pytest.approx(1.5666)
    assert sum(p.mass for p in exo_parts("foot", ModelConfig())) == pytest.approx(0.6)


def test_names_and_indices(default):
    m = default.mj_model
    for side in SIDES:
        for k, joint in enumerate(JOINTS):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{joint}_{side}")
            assert default.qpos_joint[side][k] == m.jnt_qposadr[jid]
            assert default.qvel_joint[side][k] == m.jnt_dofadr[jid]
            for prefix, ids in (("exo", default.exo_actuator), ("user", default.user_actuator)):
                aid = ids[side][k]
                assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, aid) == f"{prefix}_{joint}_{side}"
                assert m.actuator_trnid[aid, 0] == jid  # exo and user drive the same hinge
        heel, toe = default.foot_geoms[side]
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, heel) == f"heel_{side}"
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, toe) == f"toe_{side}"
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, default.floor_geom) == "floor"
    assert len(default.muscle_actuators) == 18 and "vasti_r" in default.muscle_names
    assert default.n_substeps == 2
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(3)]
    assert names == ["pelvis_tx", "pelvis_ty", "pelvis_tilt"]
    exo = default.exo_actuator["r"][0]
    assert tuple(m.actuator_ctrlrange[exo]) == (-220.0, 220.0)
    assert tuple(m.actuator_forcerange[exo]) == (-220.0, 220.0)


def test_sign_conventions(fixed):
    """Positive hip flexion moves the knee forward, knee flexion the ankle back, dorsiflexion the toe up."""
    m, d = fixed.mj_model, mujoco.MjData(fixed.mj_model)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    gid = fixed.foot_geoms["r"][1]
    mujoco.mj_forward(m, d)
    knee0, ankle0, toe0 = d.xpos[bid("shank_r")].copy(), d.xpos[bid("foot_r")].copy(), d.geom_xpos[gid].copy()
    for k, check in ((0, lambda: d.xpos[bid("shank_r")][0] > knee0[0] + 0.1),
                     (1, lambda: d.xpos[bid("foot_r")][0] < ankle0[0] - 0.1),
                     (2, lambda: d.geom_xpos[gid][2] > toe0[2] + 0.05)):
        d.qpos[:] = 0
        d.qpos[fixed.qpos_joint["r"][k]] = math.radians(30)
        mujoco.mj_forward(m, d)
        assert check(), JOINTS[k]


def test_harness_standing_zero_controls(default):
    """All controls zero: the floor carries (1 - support) x weight, nothing sinks or blows up."""
    m, d = default.mj_model, mujoco.MjData(default.mj_model)
    steps = int(3.0 / m.opt.timestep)
    grf, lowest = [], np.inf
    spheres = np.concatenate([default.foot_geoms[s] for s in SIDES])
    for i in range(steps):
        mujoco.mj_step(m, d)
        if i >= steps - int(0.5 / m.opt.timestep):
            grf.append(foot_vertical_force_native(default, d))
        lowest = min(lowest, (d.geom_xpos[spheres, 2] - m.geom_size[spheres, 0]).min())
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    expected = (1 - default.cfg.support_fraction) * default.body_weight
    total = np.mean(np.sum(grf, axis=1))
    assert total == pytest.approx(expected, rel=0.10)
    assert np.mean(grf, axis=0)[0] == pytest.approx(np.mean(grf, axis=0)[1], rel=0.05)  # symmetric stance
    assert lowest > -0.005  # < 5 mm into the floor
    assert abs(d.qpos[default.pelvis_qpos[1]]) < 0.01  # no vertical drift
    assert np.abs(d.qvel).max() < 0.05  # settled


@pytest.mark.parametrize("joint", JOINTS)
def test_joint_limits_hold_full_torque(fixed, joint):
    """Exo (and user) full torque toward each limit for 1 s: documented overrun, then held."""
    m = fixed.mj_model
    k = JOINTS.index(joint)
    lo, hi = fixed.cfg.range_deg(joint)
    for sign, limit in ((-1, lo), (1, hi)):
        for start in (0.0, limit + sign * 0.1):  # slam from neutral; push from rest, touching the stop
            d = mujoco.MjData(m)
            d.qpos[fixed.qpos_joint["r"][k]] = math.radians(start)
            d.ctrl[fixed.exo_actuator["r"][k]] = sign * 220.0
            d.ctrl[fixed.user_actuator["r"][k]] = sign * fixed.cfg.user_torque_limit[k]
            q = []
            for _ in range(int(1.0 / m.opt.timestep)):
                mujoco.mj_step(m, d)
                q.append(math.degrees(d.qpos[fixed.qpos_joint["r"][k]]))
            q = np.array(q)
            overrun = sign * (q - limit)
            assert np.isfinite(q).all()
            allowed = 8.0 if start == 0.0 else 2.0  # impact at up to ~60 rad/s vs. a push from rest
            assert overrun.max() < allowed, (joint, sign, start, overrun.max())
            assert abs(q[-1] - limit) < 0.5, (joint, sign, start, q[-1])


@pytest.mark.parametrize("joint", JOINTS)
def test_passive_muscle_torque_resists_stretch(fixed, joint):
    """Passive muscle torque opposes motion toward both range ends and grows with stretch."""
    m, d = fixed.mj_model, mujoco.MjData(fixed.mj_model)
    k = JOINTS.index(joint)
    lo, hi = fixed.cfg.range_deg(joint)
    dof = fixed.qvel_joint["r"][k]

    def torque(angle_deg: float) -> float:
        d.qpos[:] = 0
        d.qvel[:] = 0
        d.qpos[fixed.qpos_joint["r"][k]] = math.radians(angle_deg)
        mujoco.mj_forward(m, d)
        return float(d.qfrc_actuator[dof])  # only muscles: every motor ctrl is 0

    assert abs(torque(0.0)) < 0.5  # neutral standing is (almost) slack
    top = [torque(a) for a in np.linspace(hi - 20, hi, 5)]
    bottom = [torque(a) for a in np.linspace(lo + 10, lo, 5)]
    assert top[-1] < -1.0 and bottom[-1] > 0.05
    assert np.all(np.diff(top) < 0) and np.all(np.diff(bottom) >= 0)
    # the curve on the tendon is MuJoCo's fit of Thelen's passive curve
    fpmax, lmax = musc.passive_params()
    L = np.array([1.1, 1.2, 1.3, 1.4])
    ratio = musc.mujoco_passive(L, fpmax, lmax) / musc.thelen_passive(L)
    assert np.all((ratio > 0.7) & (ratio < 1.4))


def test_passive_curve_is_the_least_squares_fit():
    """The shipped (fpmax, lmax) minimise the relative-error fit to Thelen's curve: the fit over [1, 1.6]
    fixes fpmax / (b - 1)^2 alone (b = (1 + lmax) / 2 > 1.6), whose optimum has a closed form."""
    fpmax, lmax = musc.passive_params()
    b = 0.5 * (1.0 + lmax)
    assert b > 1.6  # the fitted range is all quadratic
    L = musc.PASSIVE_FIT_L
    t = musc.thelen_passive(L)
    x, w = 0.5 * (L - 1.0) ** 2, 1.0 / (t + 0.05)  # curve = c x, c = fpmax / (b - 1)^2
    c = np.sum(w**2 * x * t) / np.sum(w**2 * x * x)
    np.testing.assert_allclose(fpmax / (b - 1.0) ** 2, c, rtol=2e-4)  # the constants' 4 decimals
    best = musc.passive_fit_cost(c * (b - 1.0) ** 2, lmax)
    assert musc.passive_fit_cost(fpmax, lmax) <= best * (1 + 1e-6)
    assert musc.passive_fit_cost(fpmax * 1.01, lmax) > best * 1.001  # off the ridge costs


def test_biarticular_muscles_span_two_joints(default):
    m = default.mj_model
    for name in ("hamstrings", "rect_fem", "gastroc"):
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"mt_{name}_r")
        assert m.tendon_num[tid] == 2, name
    # hamstrings tighten with hip flexion and slacken with knee flexion
    ham = next(x for x in musc.MUSCLES if x.name == "hamstrings")
    straight = ham.normalised_length(np.radians([70, 0, 0]))
    bent = ham.normalised_length(np.radians([70, 60, 0]))
    assert straight > 1.2 > bent


def test_put_model_every_option_combination():
    from mujoco import mjx

    for pelvis, muscles, contacts in itertools.product(("harness", "fixed"), (True, False), (True, False)):
        model = build_model(ModelConfig(pelvis=pelvis, muscles=muscles, contacts=contacts))
        mx = mjx.put_model(model.mj_model)
        assert mx.nu == 12 + (18 if muscles else 0)
        assert mx.nq == 6 + (3 if pelvis == "harness" else 0)


def test_xml_is_self_contained(tmp_path, default):
    path = tmp_path / "model.xml"
    path.write_text(default.xml)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = default.mj_model
    assert (m.nq, m.nv, m.nu, m.na) == (d.nq, d.nv, d.nu, d.na)
    np.testing.assert_allclose(m.body_mass, default.mj_model.body_mass, rtol=1e-5)
    np.testing.assert_allclose(m.body_gravcomp, default.mj_model.body_gravcomp, rtol=1e-5)
    np.testing.assert_allclose(m.actuator_lengthrange, default.mj_model.actuator_lengthrange, atol=1e-6)


def test_shipped_asset_matches_default(default):
    """assets/exojax_sagittal.xml is `exojax model --xml` of the default config."""
    from exojax.paths import assets_dir

    assert (assets_dir() / "exojax_sagittal.xml").read_text() == default.xml


def test_config_rejects_bad_values():
    from exojax.config import ConfigError, from_dict

    for field, value in (("support_fraction", 1.5), ("physics_dt", 0.003), ("iterations", 0),
                         ("knee_range_deg", (5.0, 100.0)), ("exo_armature", (0.1, -1.0, 0.1))):
        with pytest.raises(ConfigError, match=field):
            from_dict(ModelConfig, {field: value}, source="test.toml")
    with pytest.raises(ConfigError, match="pelvis"):
        from_dict(ModelConfig, {"pelvis": "floating"}, source="test.toml")


def test_cli_writes_and_describes(tmp_path, capsys):
    from exojax.cli import main

    out = tmp_path / "fixed.xml"
    assert main(["model", "--pelvis", "fixed", "--no-muscles", "--xml", str(out), "--describe"]) == 0
    text = capsys.readouterr().out
    assert "thigh_r" in text and "knee_r" in text and "exo_knee_r" in text and "-5.0" in text
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 12 and m.nq == 6


def test_cli_draws_the_model(tmp_path, capsys):
    from exojax.cli import main

    out = tmp_path / "standing.png"
    assert main(["model", "--figure", str(out)]) == 0
    assert f"wrote {out} (" in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_cli_with_nothing_to_do_names_the_options(capsys):
    from exojax.cli import main

    assert main(["model"]) == 2
    assert "--figure OUT.png" in capsys.readouterr().err


def test_mjx_matches_native_mujoco(default):
    """Same initial state and controls: MJX (float32) tracks native MuJoCo over 1 s."""
    import jax
    import jax.numpy as jp
    from mujoco import mjx

    m = default.mj_model
    n = int(1.0 / m.opt.timestep)
    t = np.arange(n) * m.opt.timestep
    ctrl = np.zeros((n, m.nu))
    for si, side in enumerate(SIDES):  # gentle swinging torques, feet stay near the floor
        ph = 2 * np.pi * t / 1.1 + si * np.pi
        ctrl[:, default.exo_actuator[side]] = np.stack(
            [15 * np.sin(ph), 10 * np.sin(ph + 1), 5 * np.sin(ph + 2)], axis=1)

    d = mujoco.MjData(m)
    q_native, f_native = [], []
    for i in range(n):
        d.ctrl[:] = ctrl[i]
        mujoco.mj_step(m, d)
        q_native.append(d.qpos.copy())
        f_native.append(foot_vertical_force_native(default, d))
    q_native, f_native = np.array(q_native), np.array(f_native)

    mx = mjx.put_model(m)

    def rollout(dx, ctrls):
        def body(dx, u):
            dx = mjx.step(mx, dx.replace(ctrl=u))
            return dx, (dx.qpos, foot_vertical_force(default, dx))
        return jax.lax.scan(body, dx, ctrls)[1]

    q_mjx, f_mjx = jax.jit(rollout)(mjx.make_data(mx), jp.asarray(ctrl, dtype=jp.float32))
    q_mjx, f_mjx = np.asarray(q_mjx), np.asarray(f_mjx)
    assert np.isfinite(q_mjx).all()
    joints = np.concatenate([default.qpos_joint[s] for s in SIDES])
    assert np.degrees(np.abs(q_mjx[:, joints] - q_native[:, joints])).max() < 0.5
    assert np.abs(q_mjx[:, default.pelvis_qpos[:2]] - q_native[:, default.pelvis_qpos[:2]]).max() < 0.002
    # GRF: compare the last 0.5 s (after touchdown transients), summed over both feet
    late = slice(n // 2, None)
    # (stiff contacts make the instantaneous force jumpy: compare means and typical samples)
    diff = f_mjx[late] - f_native[late]
    assert abs(diff.sum(1).mean()) < 0.02 * default.body_weight
    assert np.median(np.abs(diff)) < 0.03 * default.body_weight
    assert f_native[late].sum(1).mean() > 0.4 * default.body_weight
