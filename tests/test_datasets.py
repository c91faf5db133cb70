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
    return {n: load_set(n) for n in ("desired", "baseline", "unseen")}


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
