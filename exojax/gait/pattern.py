"""Gait patterns on disk: one CSV per pattern plus an `index.csv` per set, strictly validated.

A set is a folder holding `index.csv` (one row per pattern:
`name,file,stride_time_s,speed_class,source,subject,statistic`) and one CSV per pattern
(`percent,hip_deg,knee_deg,ankle_deg`, 101 rows, percent 0..100 in steps of 1, from heel
strike to the next heel strike). Angles are degrees, hip flexion +, knee flexion +, ankle
dorsiflexion +, neutral standing = 0.

Loading never repairs anything: a file that breaks a rule raises `PatternError` naming the
file, the line and the value. This module is numpy-only (no jax), so the CLI and the
dataset build script stay light.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exojax.config import ConfigError
from exojax.tabular import write_csv

N_SAMPLES = 101  # 0..100 % of the gait cycle, 1 % steps; sample 100 is the next heel strike
JOINTS = ("hip", "knee", "ankle")
PATTERN_COLUMNS = ("percent", "hip_deg", "knee_deg", "ankle_deg")
INDEX_COLUMNS = ("name", "file", "stride_time_s", "speed_class", "source", "subject", "statistic")
STATISTICS = ("mean", "mean-1sd", "mean+1sd", "subject")
SET_NAMES = ("desired", "desired_trials", "baseline", "unseen", "validation")
# The paper's classes; any other lower-case identifier is accepted as a labelled extra class.
SPEED_CLASSES = ("very_slow", "slow", "medium", "fast", "natural")

# Plausible anatomical ranges of a walking pattern (degrees). Wide enough for every healthy
# and pathological gait source we use (crouch gait reaches ~70 deg knee flexion in stance,
# healthy swing ~60-70 deg), narrow enough to catch radians, wrong signs of a 90-deg offset
# or a column mix-up.
ANGLE_RANGES_DEG: dict[str, tuple[float, float]] = {
    "hip": (-40.0, 90.0),
    "knee": (-15.0, 120.0),
    "ankle": (-50.0, 40.0),
}
# Stride times outside this band are not walking (typos, milliseconds, a missing decimal point).
STRIDE_TIME_RANGE_S = (0.4, 5.0)
# Sample 100 is heel strike again; it may differ from sample 0 (stride-to-stride drift of an
# averaged cycle) but not by more than this, or the curve is not one full cycle.
MAX_SEAM_GAP_DEG = 10.0
# Every walking pattern moves at least one joint by tens of degrees; a file whose joints all
# move less than this is almost surely in radians (walking ROM in radians is ~0.3-1.2).
MIN_ROM_DEG = 3.0

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_CLASS_RE = re.compile(r"^[a-z][a-z0-9_]*$")


class PatternError(ConfigError):
    """A pattern file or set index breaks the on-disk format (the message names file and line)."""


@dataclass(frozen=True)
class Pattern:
    """One gait pattern: joint angles over one cycle (degrees) and its metadata."""

    name: str
    set: str
    angles_deg: np.ndarray  # (101, 3) [hip, knee, ankle] at 0..100 % from heel strike
    stride_time_s: float
    speed_class: str
    source: str
    subject: str
    statistic: str  # "mean" | "mean-1sd" | "mean+1sd" | "subject"

    def __post_init__(self) -> None:
        a = np.asarray(self.angles_deg, dtype=np.float64)
        if a.shape != (N_SAMPLES, 3):
            raise PatternError(f"pattern {self.name!r}: angles_deg must be (101, 3), got {a.shape}")
        a = a.copy()
        a.setflags(write=False)  # frozen means frozen: no in-place edits of a loaded pattern
        object.__setattr__(self, "angles_deg", a)
        _check_meta(self.name, self.stride_time_s, self.speed_class, self.statistic, f"pattern {self.name!r}")
        _check_angles(a, f"pattern {self.name!r}", row_offset=None)

    @property
    def rom_deg(self) -> np.ndarray:
        """Range of motion (max - min over the cycle) of hip, knee, ankle, degrees."""
        return self.angles_deg.max(axis=0) - self.angles_deg.min(axis=0)

    @property
    def knee_peak_deg(self) -> float:
        """Peak knee flexion over the cycle (the swing peak in walking), degrees."""
        return float(self.angles_deg[:, 1].max())


@dataclass(frozen=True)
class PatternSet(Sequence):
    """The patterns of one set folder, in index order."""

    patterns: tuple[Pattern, ...]
    folder: Path
    set: str = field(default="")

    def __getitem__(self, i):  # type: ignore[override]
        return self.patterns[i]

    def __len__(self) -> int:
        return len(self.patterns)

    def __iter__(self) -> Iterator[Pattern]:
        return iter(self.patterns)

    @property
    def names(self) -> list[str]:
        """Pattern names in index order."""
        return [p.name for p in self.patterns]

    @property
    def angles_deg(self) -> np.ndarray:
        """All angles stacked, (P, 101, 3) degrees."""
        return np.stack([p.angles_deg for p in self.patterns])

    @property
    def stride_time_s(self) -> np.ndarray:
        """Stride times, (P,) seconds."""
        return np.array([p.stride_time_s for p in self.patterns], dtype=np.float64)

    @property
    def speed_classes(self) -> list[str]:
        """Speed class of every pattern, in index order."""
        return [p.speed_class for p in self.patterns]

    def index(self, name: str) -> int:  # type: ignore[override]
        """Position of the pattern called `name` (ValueError naming the set if absent)."""
        for i, p in enumerate(self.patterns):
            if p.name == name:
                return i
        raise ValueError(f"no pattern {name!r} in {self.folder} (have: {', '.join(self.names)})")

    def select(self, speed_class: str) -> list[int]:
        """Indices of the patterns of one speed class."""
        return [i for i, p in enumerate(self.patterns) if p.speed_class == speed_class]


def resolve_set_folder(name_or_path: str | Path) -> Path:
    """A name in SET_NAMES -> datasets_dir()/<name>; anything else is a folder path."""
    if isinstance(name_or_path, str) and name_or_path in SET_NAMES:
        from exojax.paths import datasets_dir

        return datasets_dir() / name_or_path
    return Path(name_or_path)


def load_set(name_or_path: str | Path) -> PatternSet:
    """Load and validate a pattern set (a shipped set name or any folder of the same shape)."""
    folder = resolve_set_folder(name_or_path)
    if not folder.is_dir():
        raise PatternError(f"pattern set folder {folder} does not exist")
    index_path = folder / "index.csv"
    if not index_path.is_file():
        raise PatternError(f"{index_path}: missing (a pattern set folder needs an index.csv)")
    set_name = folder.name
    rows = _read_index(index_path)
    patterns: list[Pattern] = []
    seen_names: dict[str, int] = {}
    seen_files: dict[str, int] = {}
    for line, row in rows:
        where = f"{index_path}, line {line}"
        name = row["name"]
        if name in seen_names:
            raise PatternError(f"{where}: duplicate pattern name {name!r} (first on line {seen_names[name]})")
        seen_names[name] = line
        fname = row["file"]
        if not fname or Path(fname).is_absolute() or ".." in Path(fname).parts:
            raise PatternError(f"{where}: file {fname!r} must be a path relative to the set folder")
        if fname in seen_files:
            raise PatternError(f"{where}: file {fname!r} already listed on line {seen_files[fname]}")
        seen_files[fname] = line
        stride = _parse_float(row["stride_time_s"], f"{where}, column stride_time_s")
        _check_meta(name, stride, row["speed_class"], row["statistic"], where)
        path = folder / fname
        if not path.is_file():
            raise PatternError(f"{where}: pattern file {path} does not exist")
        angles = read_pattern_csv(path)
        patterns.append(
            Pattern(
                name=name,
                set=set_name,
                angles_deg=angles,
                stride_time_s=stride,
                speed_class=row["speed_class"],
                source=row["source"],
                subject=row["subject"],
                statistic=row["statistic"],
            )
        )
    if not patterns:
        raise PatternError(f"{index_path}: no patterns listed")
    listed = {(folder / f).resolve() for f in seen_files}
    for csv_path in sorted(folder.rglob("*.csv")):
        if csv_path.name == "index.csv" and csv_path.parent == folder:
            continue
        if csv_path.resolve() not in listed:
            raise PatternError(
                f"{csv_path}: not listed in {index_path} (add an index row for it or move it out)"
            )
    return PatternSet(patterns=tuple(patterns), folder=folder, set=set_name)


def read_pattern_csv(path: Path) -> np.ndarray:
    """Read and validate one pattern CSV -> (101, 3) degrees [hip, knee, ankle]."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise PatternError(f"{path}: empty file (expected header {','.join(PATTERN_COLUMNS)})") from None
        header = [h.strip() for h in header]
        if tuple(header) != PATTERN_COLUMNS:
            missing = [c for c in PATTERN_COLUMNS if c not in header]
            extra = [c for c in header if c not in PATTERN_COLUMNS]
            raise PatternError(
                f"{path}, line 1: columns must be exactly {','.join(PATTERN_COLUMNS)}; got "
                f"{','.join(header)}" + (f" (missing {missing})" if missing else "")
                + (f" (unexpected {extra})" if extra else "")
            )
        values = []
        for line, rec in enumerate(reader, start=2):
            if not rec or all(not c.strip() for c in rec):
                raise PatternError(f"{path}, line {line}: empty row")
            if len(rec) != len(PATTERN_COLUMNS):
                raise PatternError(f"{path}, line {line}: {len(rec)} fields, expected {len(PATTERN_COLUMNS)}")
            values.append([_parse_float(c, f"{path}, line {line}, column {col}")
                           for c, col in zip(rec, PATTERN_COLUMNS)])
    if len(values) != N_SAMPLES:
        raise PatternError(f"{path}: {len(values)} data rows, expected {N_SAMPLES} (0..100 % in 1 % steps)")
    arr = np.array(values, dtype=np.float64)
    for k in range(N_SAMPLES):
        if arr[k, 0] != float(k):
            raise PatternError(
                f"{path}, line {k + 2}: percent is {arr[k, 0]:g}, expected {k} (percent must run 0..100 in steps of 1)"
            )
    _check_angles(arr[:, 1:], str(path), row_offset=2)
    _check_rom(arr[:, 1:], str(path))
    return arr[:, 1:]


def write_set(folder: Path, patterns: Sequence[Pattern], decimals: int = 4) -> None:
    """Write patterns as a set folder (index.csv + <name>.csv), deterministic text."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = [p.name for p in patterns]
    if len(set(names)) != len(names):
        raise PatternError(f"{folder}: duplicate pattern names {sorted(n for n in names if names.count(n) > 1)}")
    for p in patterns:
        rows = [dict(zip(PATTERN_COLUMNS, [str(k), *(_fmt(v, decimals) for v in p.angles_deg[k])]))
                for k in range(N_SAMPLES)]
        write_csv(folder / f"{p.name}.csv", rows, PATTERN_COLUMNS, cell=str, lineterminator="\n")
    index = [dict(zip(INDEX_COLUMNS, [p.name, f"{p.name}.csv", _fmt(p.stride_time_s, 4), p.speed_class, p.source,
                                      p.subject, p.statistic])) for p in patterns]
    write_csv(folder / "index.csv", index, INDEX_COLUMNS, cell=str, lineterminator="\n")


def _fmt(v: float, decimals: int) -> str:
    s = f"{v:.{decimals}f}"
    return "0." + "0" * decimals if s.lstrip("-") == "0." + "0" * decimals else s  # no "-0.0000"


def _read_index(path: Path) -> list[tuple[int, dict[str, str]]]:
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise PatternError(f"{path}: empty file (expected header {','.join(INDEX_COLUMNS)})") from None
        missing = [c for c in INDEX_COLUMNS if c not in header]
        extra = [c for c in header if c not in INDEX_COLUMNS]
        if missing or extra or len(header) != len(INDEX_COLUMNS):
            raise PatternError(
                f"{path}, line 1: columns must be {','.join(INDEX_COLUMNS)}; got {','.join(header)}"
                + (f" (missing {missing})" if missing else "")
                + (f" (unexpected {extra})" if extra else "")
            )
        rows = []
        for line, rec in enumerate(reader, start=2):
            if not rec or all(not c.strip() for c in rec):
                continue  # a trailing blank line is not a pattern
            if len(rec) != len(header):
                raise PatternError(f"{path}, line {line}: {len(rec)} fields, expected {len(header)}")
            rows.append((line, {h: c.strip() for h, c in zip(header, rec)}))
    return rows


def _parse_float(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise PatternError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise PatternError(f"{where}: {text!r} is not finite")
    return v


def _check_meta(name: str, stride: float, speed_class: str, statistic: str, where: str) -> None:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise PatternError(f"{where}: name {name!r} must be letters, digits, '_', '.', '+', '-'")
    try:
        stride_f = float(stride)
    except (TypeError, ValueError):
        raise PatternError(f"{where}: stride_time_s {stride!r} is not a number") from None
    lo, hi = STRIDE_TIME_RANGE_S
    if not math.isfinite(stride_f) or stride_f <= 0:
        raise PatternError(f"{where}: stride_time_s {stride!r} must be positive and finite")
    if not lo <= stride_f <= hi:
        raise PatternError(f"{where}: stride_time_s {stride_f:g} s outside the plausible walking range {lo}..{hi} s")
    if not isinstance(speed_class, str) or not _CLASS_RE.match(speed_class):
        raise PatternError(
            f"{where}: speed_class {speed_class!r} must be a lower-case identifier "
            f"(one of {', '.join(SPEED_CLASSES)} or a labelled extra)"
        )
    if statistic not in STATISTICS:
        raise PatternError(f"{where}: statistic {statistic!r} must be one of {', '.join(STATISTICS)}")


def _check_angles(a: np.ndarray, where: str, row_offset: int | None) -> None:
    """Finite, inside ANGLE_RANGES_DEG, seam gap below MAX_SEAM_GAP_DEG; a is (101, 3) degrees."""
    for j, joint in enumerate(JOINTS):
        col = a[:, j]
        lo, hi = ANGLE_RANGES_DEG[joint]
        bad = np.flatnonzero(~np.isfinite(col) | (col < lo) | (col > hi))
        if bad.size:
            k = int(bad[0])
            loc = f"line {k + row_offset}" if row_offset is not None else f"sample {k}"
            raise PatternError(
                f"{where}, {loc}: {joint}_deg = {col[k]:g} outside the plausible range {lo:g}..{hi:g} deg"
            )
        gap = abs(col[-1] - col[0])
        if gap > MAX_SEAM_GAP_DEG:
            raise PatternError(
                f"{where}: {joint}_deg differs by {gap:.1f} deg between 0 % and 100 % (both heel strike; "
                f"more than {MAX_SEAM_GAP_DEG:g} deg means the curve is not one gait cycle)"
            )


def _check_rom(a: np.ndarray, where: str) -> None:
    """Refuse a (101, 3) pattern whose every joint moves less than MIN_ROM_DEG (radians)."""
    rom = a.max(axis=0) - a.min(axis=0)
    if np.all(rom < MIN_ROM_DEG):
        shown = ", ".join(f"{j} {r:.2f}" for j, r in zip(JOINTS, rom))
        raise PatternError(
            f"{where}: range of motion below {MIN_ROM_DEG:g} deg on every joint ({shown}); "
            "values look like radians; the format is degrees"
        )
