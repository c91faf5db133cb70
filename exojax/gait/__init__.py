"""Gait data: patterns on disk (numpy) and their device table with a jit-able lookup (jax).

`Pattern`, `PatternSet`, `PatternError`, `load_set` and the format constants import without
jax; `GaitTable`, `lookup` and `scale` import jax on first use, so `exojax data --help` and the
dataset build script stay fast.
"""

from __future__ import annotations

from typing import Any

from exojax.gait.pattern import (
    ANGLE_RANGES_DEG,
    INDEX_COLUMNS,
    JOINTS,
    MAX_SEAM_GAP_DEG,
    N_SAMPLES,
    PATTERN_COLUMNS,
    SET_NAMES,
    SPEED_CLASSES,
    STATISTICS,
    STRIDE_TIME_RANGE_S,
    Pattern,
    PatternError,
    PatternSet,
    load_set,
    read_pattern_csv,
    write_set,
)

_LAZY = {"GaitTable", "lookup", "scale", "closed_samples_deg", "spline_coefficients"}

__all__ = [
    "ANGLE_RANGES_DEG",
    "INDEX_COLUMNS",
    "JOINTS",
    "MAX_SEAM_GAP_DEG",
    "N_SAMPLES",
    "PATTERN_COLUMNS",
    "SET_NAMES",
    "SPEED_CLASSES",
    "STATISTICS",
    "STRIDE_TIME_RANGE_S",
    "Pattern",
    "PatternError",
    "PatternSet",
    "load_set",
    "read_pattern_csv",
    "write_set",
    *sorted(_LAZY),
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from exojax.gait import table

        return getattr(table, name)
    raise AttributeError(f"module 'exojax.gait' has no attribute {name!r}")
