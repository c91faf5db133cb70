"""Pattern sets on disk: loading the shipped sets and every validation error of a broken copy."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from exojax.gait import (
    INDEX_COLUMNS,
    N_SAMPLES,
    Pattern,
    PatternError,
    load_set,
    write_set,
)
from exojax.paths import datasets_dir


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    """A writable copy of the shipped desired set."""
    dst = tmp_path / "desired"
    shutil.copytree(datasets_dir() / "desired", dst)
    return dst


def _rows(path: Path) -> list[list[str]]:
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    with open(path, "w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


def _first_file(folder: Path) -> Path:
    return folder / _rows(folder / "index.csv")[1][1]


@pytest.mark.parametrize("name", ["desired", "baseline", "unseen"])
def test_shipped_sets_load(name: str) -> None:
    ps = load_set(name)
    assert len(ps) >= 5
    assert ps.angles_deg.shape == (len(ps), N_SAMPLES, 3)
    assert ps.stride_time_s.shape == (len(ps),)
    assert len(ps.speed_classes) == len(ps) == len(ps.names)
    assert ps.folder == datasets_dir() / name
    assert all(p.set == name for p in ps)
    assert ps[ps.index(ps.names[-1])].name == ps.names[-1]
    # the loaded arrays are read-only: a frozen pattern cannot be edited in place
    with pytest.raises(ValueError):
        ps[0].angles_deg[0, 0] = 1.0


def test_any_folder_of_the_same_shape_loads(folder: Path) -> None:
    ps = load_set(folder)
    assert len(ps) == len(load_set("desired"))
    assert np.array_equal(ps.angles_deg, load_set("desired").angles_deg)


def test_user_can_add_a_pattern(folder: Path) -> None:
    src = load_set(folder)
    new = Pattern(
        name="my_pattern", set="desired", angles_deg=src[0].angles_deg * 0.9, stride_time_s=1.2,
        speed_class="my_extra", source="me", subject="S1", statistic="subject",
    )
    write_set(folder, [*src, new])
    ps = load_set(folder)
    p = ps[ps.index("my_pattern")]
    assert p.speed_class == "my_extra" and p.stride_time_s == 1.2
    np.testing.assert_allclose(p.angles_deg, src[0].angles_deg * 0.9, atol=1e-4)


def _break_pattern(folder: Path, edit) -> Path:
    path = _first_file(folder)
    rows = _rows(path)
    edit(rows)
    _write_rows(path, rows)
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda r: r[0].__setitem__(2, "knee"), "columns must be exactly"),
        (lambda r: [row.pop() for row in r], "missing ['ankle_deg']"),
        (lambda r: r.pop(), "100 data rows, expected 101"),
        (lambda r: r.append(["101", "0", "0", "0"]), "102 data rows"),
        (lambda r: r[11].__setitem__(2, "nan"), "line 12, column knee_deg: 'nan' is not finite"),
        (lambda r: r[11].__setitem__(1, "abc"), "line 12, column hip_deg: 'abc' is not a number"),
        (lambda r: r[21].__setitem__(2, "150"), "line 22: knee_deg = 150 outside the plausible range"),
        (lambda r: r[31].__setitem__(3, "-60"), "line 32: ankle_deg = -60 outside"),
        (lambda r: r[6].__setitem__(0, "5.5"), "line 7: percent is 5.5, expected 5"),
        (lambda r: r[101].__setitem__(2, str(float(r[1][2]) + 30)), "between 0 % and 100 %"),
        (lambda r: r[5].append("1"), "line 6: 5 fields"),
    ],
)
def test_broken_pattern_file(folder: Path, edit, message: str) -> None:
    path = _break_pattern(folder, edit)
    with pytest.raises(PatternError) as err:
        load_set(folder)
    assert str(path) in str(err.value)
    assert message in str(err.value)


def test_pattern_in_radians_is_refused(folder: Path) -> None:
    # Radians fit inside every plausible-angle range, so only the range of motion catches them.
    def to_radians(rows: list[list[str]]) -> None:
        for row in rows[1:]:
            row[1:] = [f"{np.deg2rad(float(v)):.4f}" for v in row[1:]]

    path = _break_pattern(folder, to_radians)
    with pytest.raises(PatternError) as err:
        load_set(folder)
    assert str(path) in str(err.value)
    assert "values look like radians; the format is degrees" in str(err.value)


def _break_index(folder: Path, edit) -> None:
    rows = _rows(folder / "index.csv")
    edit(rows)
    _write_rows(folder / "index.csv", rows)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda r: r[2].__setitem__(2, "0"), "line 3: stride_time_s 0.0 must be positive"),
        (lambda r: r[2].__setitem__(2, "-1.1"), "must be positive and finite"),
        (lambda r: r[2].__setitem__(2, "inf"), "line 3, column stride_time_s: 'inf' is not finite"),
        (lambda r: r[2].__setitem__(2, "1,1"), "'1,1' is not a number"),
        (lambda r: r[2].__setitem__(2, "fast"), "'fast' is not a number"),
        (lambda r: r[2].__setitem__(2, "1100"), "outside the plausible walking range"),
        (lambda r: r[3].__setitem__(0, r[1][0]), "line 4: duplicate pattern name"),
        (lambda r: r[3].__setitem__(1, r[1][1]), "line 4: file"),
        (lambda r: r[2].__setitem__(1, "nothere.csv"), "nothere.csv does not exist"),
        (lambda r: r[2].__setitem__(1, "../x.csv"), "must be a path relative to the set folder"),
        (lambda r: r[2].__setitem__(6, "median"), "statistic 'median' must be one of"),
        (lambda r: r[2].__setitem__(3, "Fast!"), "speed_class 'Fast!'"),
        (lambda r: r[2].__setitem__(0, "a b"), "name 'a b'"),
        (lambda r: [row.pop(2) for row in r], "missing ['stride_time_s']"),
        (lambda r: r[0].__setitem__(4, "origin"), "unexpected ['origin']"),
        (lambda r: r.pop(5), "not listed in"),
        (lambda r: r.__delitem__(slice(1, None)), "no patterns listed"),
    ],
)
def test_broken_index(folder: Path, edit, message: str) -> None:
    _break_index(folder, edit)
    with pytest.raises(PatternError) as err:
        load_set(folder)
    assert message in str(err.value)
    assert str(folder) in str(err.value)


def test_missing_index_and_folder(folder: Path, tmp_path: Path) -> None:
    (folder / "index.csv").unlink()
    with pytest.raises(PatternError, match="index.csv: missing"):
        load_set(folder)
    with pytest.raises(PatternError, match="does not exist"):
        load_set(tmp_path / "nowhere")


def test_index_columns_are_the_contract() -> None:
    assert INDEX_COLUMNS == ("name", "file", "stride_time_s", "speed_class", "source", "subject", "statistic")
    header = _rows(datasets_dir() / "desired" / "index.csv")[0]
    assert tuple(header) == INDEX_COLUMNS
    header = _rows(datasets_dir() / "desired" / "very_slow_mean.csv")[0]
    assert header == ["percent", "hip_deg", "knee_deg", "ankle_deg"]


def test_pattern_constructor_validates() -> None:
    good = load_set("desired")[0]
    kw = dict(name="x", set="s", stride_time_s=1.0, speed_class="slow", source="", subject="", statistic="mean")
    with pytest.raises(PatternError, match=r"\(101, 3\)"):
        Pattern(angles_deg=np.zeros((100, 3)), **kw)
    bad = np.array(good.angles_deg)
    bad[50, 1] = np.nan
    with pytest.raises(PatternError, match="sample 50: knee_deg = nan"):
        Pattern(angles_deg=bad, **kw)
    with pytest.raises(PatternError, match="stride_time_s"):
        Pattern(angles_deg=good.angles_deg, **{**kw, "stride_time_s": float("nan")})
