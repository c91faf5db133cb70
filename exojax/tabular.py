"""Tables as text: the package's one CSV writer (and reader) and its one Markdown table builder.

Rows are dicts written in a fixed column order. Each caller chooses how a value becomes a
cell (`cell`): the run folder's files keep floats at full precision and NaN / None empty
(`full_precision`, the default), the evaluation tables round floats, the pattern sets write
preformatted text. Numpy-only callers (the gait package) use it too: no jax, no numpy here.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any


def full_precision(v: Any) -> str:
    """A CSV cell: floats as repr (round-trip exact), NaN and None empty, anything else str."""
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def write_csv(path: str | Path, rows: Iterable[dict[str, Any]], columns: Sequence[str], *,
              cell: Callable[[Any], str] = full_precision, lineterminator: str = "\r\n") -> None:
    """Write rows with a fixed column order (a missing key is an empty cell), atomically.

    The file is written beside `path` and renamed over it, so a reader never sees half a
    table. `lineterminator` is the csv module's (its default "\\r\\n" unless a format says
    otherwise).
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator=lineterminator)
        w.writerow(columns)
        for r in rows:
            w.writerow([cell(r.get(c)) for c in columns])
    tmp.replace(path)


def append_csv(path: str | Path, row: dict[str, Any], columns: Sequence[str], *,
               cell: Callable[[Any], str] = full_precision) -> None:
    """Append one row (the header is written first when the file is new or empty)."""
    path = Path(path)
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(columns)
        w.writerow([cell(row.get(c)) for c in columns])
        fh.flush()


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts of strings."""
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def markdown_table(columns: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table as lines: the header, the separator, one line per row of cell texts."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines
