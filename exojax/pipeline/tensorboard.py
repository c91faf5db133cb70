"""`train.tensorboard = true`: every metrics.csv row also as TensorBoard scalars in RUN/tensorboard/.

metrics.csv stays the record; the event files mirror it. Each row becomes one scalar per
numeric column (tag = the column name, so any column a row has, validation columns
included, is written without a list kept here) at global step = the row's `env_steps`;
empty and NaN cells (`compile_s` after a training attempt's first row, the MAE of a chunk in
which no episode finished) are left out. A resumed run first drops the rows after the
restored checkpoint from metrics.csv (`training_attempt.TrainingAttempt`), so the event files
are rewritten from the rows kept and then appended to: every step appears once, and the
first event of the new file purges the old steps in a TensorBoard that is already watching
the folder.

tensorboardX is an optional dependency (`pip install 'exojax[tensorboard]'`): `require`
stops a run that asks for it without it before any folder is made or anything compiles.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from exojax.config import ConfigError

FOLDER = "tensorboard"
STEP = "env_steps"  # the x axis: env steps summed over all envs
PIN = "tensorboardX==2.6.5"
INSTALL = f"pip install 'exojax[tensorboard]' (or pip install {PIN})"
_EVENTS = "events.out.tfevents."


def require(enabled: bool, source: str | Path | None = None) -> None:
    """ValueError naming train.tensorboard (of the config file `source`, if given) and the install
    command when `enabled` and tensorboardX is missing."""
    if not enabled:
        return
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        where = f" in {source}" if source is not None else ""
        raise ConfigError(f"train.tensorboard = true{where} needs the optional package tensorboardX, which is not "
                         f"installed: {INSTALL}; or set train.tensorboard = false") from None


def scalars(row: Mapping[str, Any]) -> dict[str, float]:
    """The row's finite numeric cells except the step column, as {tag: value}."""
    out = {}
    for k, v in row.items():
        if k == STEP or v is None or isinstance(v, bool) or v == "":
            continue
        try:
            x = float(v)
        except (TypeError, ValueError):  # a text column: not a scalar
            continue
        if math.isfinite(x):
            out[k] = x
    return out


class MetricsBoard:
    """The event files of one run folder: `write(row)` per metrics row, `close()` at the end.

    `rows`: the rows metrics.csv already holds (a resumed run's); older event files are
    replaced by them, so no step is written twice.
    """

    def __init__(self, run_dir: str | Path, rows: Iterable[Mapping[str, Any]] = ()) -> None:
        from tensorboardX import SummaryWriter

        self.folder = Path(run_dir) / FOLDER
        self.folder.mkdir(parents=True, exist_ok=True)
        for f in self.folder.glob(_EVENTS + "*"):  # only our own event files
            f.unlink()
        rows = list(rows)
        first = int(rows[0][STEP]) if rows else 0
        # purge_step: a TensorBoard already showing the old files drops their steps >= first.
        self.writer = SummaryWriter(str(self.folder), purge_step=first, flush_secs=30)
        for r in rows:
            self.write(r, flush=False)
        self.writer.flush()

    def write(self, row: Mapping[str, Any], *, flush: bool = True) -> None:
        """Add one metrics row (its `env_steps` is the step)."""
        step = int(row[STEP])
        for tag, value in scalars(row).items():
            self.writer.add_scalar(tag, value, step)
        if flush:  # chunks are seconds apart: let a watching TensorBoard see each one
            self.writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.close()


def read_scalars(folder: str | Path) -> dict[str, list[tuple[int, float]]]:
    """{tag: [(step, value), ...]} from every event file in `folder`, in file order (for checks).

    Reads the TFRecord framing (length, CRC, event, CRC) and decodes with tensorboardX's
    Event protobuf, so it needs no TensorBoard install. Values are float32, as stored.
    """
    import struct

    from tensorboardX.proto.event_pb2 import Event

    out: dict[str, list[tuple[int, float]]] = {}
    for f in sorted(Path(folder).glob(_EVENTS + "*")):
        data = f.read_bytes()
        pos = 0
        while pos + 12 <= len(data):
            (n,) = struct.unpack("<Q", data[pos:pos + 8])
            event = Event.FromString(data[pos + 12:pos + 12 + n])
            pos += 12 + n + 4
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((int(event.step), float(v.simple_value)))
    return out
