"""The shipped tables: contents, physiological sanity checks, and reproduction from the raw data."""

from __future__ import annotations

import filecmp
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exojax.gait import SET_NAMES, SPEED_CLASSES, load_set
from exojax.paths import REPO_ROOT, datasets_dir

RAW = REPO_ROOT.parent / "shared" / "datasets" / "raw"
GRADED = ("very_slow", "slow", "medium", "fast")


@pytest.fixture(scope="module")
def sets():
    return {n: load_set(n) for n in ("desired", "baseline", "unseen", "validation")}


def _mean(ps, cls):
    (i,) = [i for i, p in enumerate(ps) if p.speed_class == cls and p.statistic == "mean"]
    return ps[i]


def test_desired_has_every_class_with_mean_and_sd_band(sets) -> None:
    d = sets["desired"]
    assert len(d) >= 15
    for cls in SPEED_CLASSES:
        stats = sorted(p.statistic for p in d if p.speed_class == cls)
        assert stats == ["mean", "mean+1sd", "mean-1sd"], cls
        m = _mean(d, cls)
        lo, hi = (next(p for p in d if p.speed_class == cls and p.statistic == s) for s in ("mean-1sd", "mean+1sd"))
        np.testing.assert_allclose((lo.angles_deg + hi.angles_deg) / 2, m.angles_deg, atol=2e-4)
        assert np.all(hi.angles_deg >= lo.angles_deg)


def test_natural_knee_swing_peak_is_healthy(sets) -> None:
    m = _mean(sets["desired"], "natural")
    assert 50.0 <= m.knee_peak_deg <= 75.0
    assert 60 <= int(np.argmax(m.angles_deg[:, 1])) <= 80  # swing peak in late cycle: heel strike at 0 %
    assert abs(m.angles_deg[0, 1]) < 10.0  # knee near extension at heel strike
    for p in sets["unseen"]:
        assert 50.0 <= p.knee_peak_deg <= 75.0, p.name
        assert 60 <= int(np.argmax(p.angles_deg[:, 1])) <= 80, p.name


def test_hip_rom_and_cadence_grow_with_speed_class(sets) -> None:
    d = sets["desired"]
    hip_rom = [_mean(d, c).rom_deg[0] for c in GRADED]
    stride = [_mean(d, c).stride_time_s for c in GRADED]
    assert all(a < b for a, b in zip(hip_rom, hip_rom[1:])), hip_rom
    assert all(a > b for a, b in zip(stride, stride[1:])), stride
    assert hip_rom[-1] - hip_rom[0] > 8.0


def test_stroke_paretic_knee_rom_clearly_smaller_than_healthy(sets) -> None:
    healthy = _mean(sets["desired"], "natural").rom_deg[1]
    b = sets["baseline"]
    subjects = sorted({p.subject for p in b})
    assert subjects == ["ST03", "ST06", "ST08", "ST09", "ST11", "ST12", "ST14"]
    roms = {s: np.mean([p.rom_deg[1] for p in b if p.subject == s]) for s in subjects}
    assert max(roms.values()) < healthy - 8.0, roms
    assert np.mean(list(roms.values())) < 0.7 * healthy
    assert all(p.statistic == "subject" for p in b)
    for p in b:  # periodic closure of the re-aligned phase averages
        assert np.array_equal(p.angles_deg[0], p.angles_deg[100]), p.name


def test_unseen_is_healthy_held_out_and_classed(sets) -> None:
    u, d = sets["unseen"], sets["desired"]
    assert len(u) >= 5
    desired_classes = {p.speed_class for p in d}
    assert {p.speed_class for p in u} <= desired_classes
    desired_subjects = {s for p in d for s in p.subject.removeprefix("WBDS").split("+")}
    held_out = [p.subject.removeprefix("WBDS") for p in u if p.source.startswith("fukuchi")]
    assert held_out and not set(held_out) & desired_subjects
    for p in u:  # class = desired class whose mean stride time is nearest
        best = min(desired_classes, key=lambda c: abs(_mean(d, c).stride_time_s - p.stride_time_s))
        assert abs(_mean(d, best).stride_time_s - p.stride_time_s) == pytest.approx(
            abs(_mean(d, p.speed_class).stride_time_s - p.stride_time_s)
        ), p.name


def test_validation_sources_are_used_in_no_other_set(sets) -> None:
    v = sets["validation"]
    assert sorted(p.source for p in v) == ["pinzone2014_children"] * 2 + ["schwartz2008_children"] * 5 + ["scone_norm"]
    others = {p.source for n in ("desired", "unseen") for p in sets[n]} | {p.source for p in load_set("desired_trials")}
    assert not {p.source for p in v} & others
    assert not any("fukuchi" in p.source or "winner" in p.source or "opensim" in p.source for p in v)
    assert all(p.statistic == "mean" for p in v)
    assert all("children" in p.source for p in v if p.source != "scone_norm")  # labelled as children
    d = sets["desired"]
    desired_classes = {p.speed_class for p in d}
    for p in v:  # class = desired class whose mean stride time is nearest, as for the unseen set
        best = min(abs(_mean(d, c).stride_time_s - p.stride_time_s) for c in desired_classes)
        assert abs(_mean(d, p.speed_class).stride_time_s - p.stride_time_s) == pytest.approx(best), p.name
        assert 60 <= int(np.argmax(p.angles_deg[:, 1])) <= 80, p.name  # heel strike at 0 %: knee peak in swing
        assert abs(p.angles_deg[0, 1]) < 10.0, p.name


def test_validation_scone_ankle_carries_its_norm_offset(sets) -> None:
    (scone,) = [p for p in sets["validation"] if p.source == "scone_norm"]
    ankle = scone.angles_deg[:, 2]
    # default.zml stores the ankle 20 deg low (norm_offset = 20): -22.3 at 0 %, max -7.5, min -39.9
    assert ankle[0] == pytest.approx(-2.3, abs=1e-9)
    assert ankle.max() == pytest.approx(12.5, abs=1e-9) and ankle.min() == pytest.approx(-19.9, abs=1e-9)
    assert scone.angles_deg[0, 0] == pytest.approx(33.0, abs=1e-9)  # hip: no offset
    assert scone.stride_time_s == _mean(sets["desired"], "natural").stride_time_s


def test_validation_schwartz_stride_times_follow_dimensionless_cadence(sets) -> None:
    v = {p.name: p for p in sets["validation"]}
    order = ("very_slow", "slow", "free", "fast", "very_fast")
    # the supplement's mean dimensionless cadence per class (sheet ANOVA): T = 2 / (f^ sqrt(g / L))
    cadence = (0.3371554567493847, 0.4550383745737894, 0.5647953287399871, 0.6622475996333951, 0.7575141857298476)
    leg = np.mean([0.86, 0.91, 0.84, 0.97, 0.84, 0.98, 0.78, 0.85])  # desired subjects 05-09, 11-13
    for name, c in zip(order, cadence):
        assert v[f"schwartz2008_{name}"].stride_time_s == pytest.approx(round(2.0 / (c * np.sqrt(9.81 / leg)), 4),
                                                                        abs=1e-12)
    hip_rom = [v[f"schwartz2008_{n}"].rom_deg[0] for n in order]
    assert all(a < b for a, b in zip(hip_rom, hip_rom[1:])), hip_rom  # hip ROM grows with speed
    for c in ("centre1", "centre2"):  # children at self-selected speed: the Schwartz free stride time
        assert v[f"pinzone2014_{c}"].stride_time_s == v["schwartz2008_free"].stride_time_s


def test_stride_times_are_plausible(sets) -> None:
    for n, ps in sets.items():
        assert np.all((ps.stride_time_s > 0.7) & (ps.stride_time_s < 2.6)), n
    # slower stroke walking -> longer strides, per subject
    b = sets["baseline"]
    for s in {p.subject for p in b}:
        pats = sorted((p for p in b if p.subject == s), key=lambda p: int(p.name.split("_v")[1]))
        st = [p.stride_time_s for p in pats]
        assert all(x > y for x, y in zip(st, st[1:])), s


@pytest.mark.skipif(not RAW.is_dir(), reason=f"raw data folder {RAW} not present (tables cannot be rebuilt here)")
def test_build_reproduces_committed_tables(tmp_path: Path) -> None:
    # exactly as a user runs it: a plain script from the clone
    res = subprocess.run(
        [sys.executable, str(REPO_ROOT / "datasets" / "build.py"), "--raw", str(RAW), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 0, res.stderr
    shipped = datasets_dir()
    for name in SET_NAMES:
        built = sorted(f.name for f in (tmp_path / name).iterdir())
        committed = sorted(f.name for f in (shipped / name).iterdir())
        assert built == committed, name
        match, mismatch, errors = filecmp.cmpfiles(tmp_path / name, shipped / name, built, shallow=False)
        assert not mismatch and not errors, (name, mismatch, errors)
    assert filecmp.cmp(tmp_path / "build_log.md", shipped / "build_log.md", shallow=False)
