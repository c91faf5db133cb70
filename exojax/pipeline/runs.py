"""Run folders: where a run lives, what it holds, and the rules that keep runs from clobbering each other.

A run folder `DIR/` holds `config.toml` (the resolved ExperimentConfig), `run.json` (host
facts: device count, versions, timings, status), `metrics.csv`, `train.log`,
`checkpoints/` and `policy/`. Rules:

- a new run goes into an empty or missing folder, or into a folder that already holds the
  *same* run (same resolved config), which is then continued; anything else is refused,
  nothing is ever overwritten;
- one process at a time trains in a folder (`DIR/.lock` holds its pid and host; a lock
  left behind by a dead process is taken over).

No jax import here.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
from pathlib import Path
from typing import Any, Iterable

from exojax.config import ConfigError, to_dict
from exojax.experiment import ExperimentConfig, load_experiment
from exojax.tabular import append_csv as append_csv  # the run folder's CSV files (metrics.csv, summary.csv, ...)
from exojax.tabular import read_csv
from exojax.tabular import write_csv as write_csv

CONFIG = "config.toml"
SWEEP_CONFIG = "sweep.toml"  # a sweep folder's shared config (its members' config.toml add seed and values)
SWEEP_LOG = "sweep.log"
MEMBERS = "members"  # a sweep folder's members/<k>/ run folders
RUN_JSON = "run.json"
ATTEMPTS = "attempts"  # run.json's list of training attempts: one entry per process that trained the folder
_ATTEMPTS_BEFORE = "sessions"  # older run.json files hold that list under this key: read as ATTEMPTS
METRICS = "metrics.csv"
LOG = "train.log"
CHECKPOINTS = "checkpoints"
POLICY = "policy"
LOCK = ".lock"


class RunFolderError(FileExistsError):
    """A folder that cannot take this run (holds another run, or other files)."""


def timestamp(now: _dt.datetime | None = None) -> str:
    """Local time as YYYYmmdd-HHMMSS (sortable, no characters shells dislike)."""
    return (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")


def default_run_dir(cfg: ExperimentConfig, root: str | Path = "runs", now: _dt.datetime | None = None) -> Path:
    """`root/<name>-seed<seed>-<timestamp>`, with a -2, -3 ... suffix if that folder exists."""
    base = Path(root) / f"{cfg.name}-seed{cfg.seed}-{timestamp(now)}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dict -> {"a.b.c": value}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat(v, key + "."))
        else:
            out[key] = v
    return out


def config_diff(a: ExperimentConfig, b: ExperimentConfig, ignore: Iterable[str] = ("exojax_version",)) -> list[str]:
    """Keys whose values differ between two configs, as 'key: a -> b'."""
    fa, fb = flat(to_dict(a)), flat(to_dict(b))
    skip = set(ignore)
    return [f"{k}: {fa.get(k)!r} -> {fb.get(k)!r}" for k in sorted(set(fa) | set(fb))
            if k not in skip and fa.get(k) != fb.get(k)]


def read_config(run_dir: str | Path) -> ExperimentConfig:
    """The resolved config of a run folder (errors name the file)."""
    path = Path(run_dir) / CONFIG
    if not Path(run_dir).is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist")
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: {run_dir} is not an exojax run folder")
    return load_experiment(path)


def check_version(cfg: ExperimentConfig, path: Path, current: str) -> None:
    """Refuse to continue a run written by another exojax version (its program may differ)."""
    if cfg.exojax_version and cfg.exojax_version != current:
        raise ConfigError(f"{path}: written by exojax {cfg.exojax_version}, this is exojax {current}; a resumed "
                          "run would not match the interrupted one. Use that version, or start a new run")


def claim_run_dir(cfg: ExperimentConfig, out: str | Path | None, root: str | Path = "runs") -> tuple[Path, bool]:
    """Where a new run of `cfg` goes, and whether that folder already holds this run (continue it).

    Refuses (RunFolderError) a folder that holds a different run (listing the differing
    keys) or any other non-empty folder.
    """
    if out is None:
        return default_run_dir(cfg, root), False
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"--out {out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return out, False
    if not (out / CONFIG).is_file():
        raise RunFolderError(f"--out {out} is not empty and holds no exojax run ({CONFIG} missing); "
                             "refusing to write into it: choose an empty or new folder")
    try:
        old = load_experiment(out / CONFIG)
    except (ConfigError, ValueError) as err:
        raise RunFolderError(f"--out {out} holds a run whose {CONFIG} cannot be read ({err}); refusing to "
                             "overwrite it: choose another folder") from None
    diff = config_diff(old, cfg)
    if diff:
        shown = "; ".join(diff[:6]) + (f"; ... ({len(diff)} keys)" if len(diff) > 6 else "")
        raise RunFolderError(f"--out {out} already holds a different run ({shown}); refusing to overwrite it: "
                             "choose another folder, or continue that run with `exojax train --resume "
                             f"{out}`")
    return out, True


class RunLock:
    """Exclusive lock on a run folder for the life of a `with` block (taken by the process that writes the folder,
    `writes_here`: the other processes of a multi-process run hold none)."""

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / LOCK
        self.held = False

    def __enter__(self) -> "RunLock":
        if not writes_here():
            return self
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = self._owner()
                if owner is not None and _alive(owner):
                    raise RunFolderError(f"{self.path.parent} is in use by process {owner['pid']} on "
                                         f"{owner['host']} (lock {self.path}); wait for it or stop it") from None
                self.path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            self.held = True
            return self
        raise RunFolderError(f"could not take the lock {self.path}")

    def _owner(self) -> dict[str, Any] | None:
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def __exit__(self, *exc: object) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def _alive(owner: dict[str, Any]) -> bool:
    if owner.get("host") != socket.gethostname():
        return True  # another host's process: cannot check, assume it runs
    try:
        os.kill(int(owner["pid"]), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, KeyError, TypeError):
        return True
    return True


def writes_here() -> bool:
    """Whether this process writes the folder's files: always, except on processes 1.. of a jax.distributed run
    (every process trains; process 0 writes the one folder they share, orbax checkpoints apart)."""
    import sys

    jax = sys.modules.get("jax")  # not imported: no distributed run
    return jax is None or jax.process_index() == 0


def read_run_json(run_dir: str | Path) -> dict[str, Any]:
    """`run.json` of a run folder ({} when absent); an older file's list of attempts comes under `ATTEMPTS`."""
    path = Path(run_dir) / RUN_JSON
    if not path.is_file():
        return {}
    try:
        info = json.loads(path.read_text())
    except ValueError as err:
        raise ConfigError(f"{path}: not valid JSON: {err}") from None
    if isinstance(info, dict) and _ATTEMPTS_BEFORE in info and ATTEMPTS not in info:
        info = {(ATTEMPTS if k == _ATTEMPTS_BEFORE else k): v for k, v in info.items()}  # same place, new key
    return info


def write_run_json(run_dir: str | Path, info: dict[str, Any]) -> None:
    """Replace `run.json` atomically."""
    path = Path(run_dir) / RUN_JSON
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(info, indent=2, default=_json_default) + "\n")
    tmp.replace(path)


def _json_default(v: Any) -> Any:
    if hasattr(v, "item"):
        return v.item()
    if hasattr(v, "tolist"):
        return v.tolist()
    raise TypeError(f"cannot write {type(v).__name__} to JSON")


def eval_overall(result: dict | None, run_dir: Path, stage: int | str,
                 folder: str = "policy") -> dict[str, float] | None:
    """{joint: MAE deg} of the stage `stage` (1, 2, "val") overall table of an evaluation of `run_dir`.

    From `result`, `exojax.eval.run.evaluate_run`'s summary ({"out_dir": ..., "stages":
    {stage: {"overall": rows, ...}}}, rows with joint and mae_deg_mean); with no result, from
    the CSV it wrote (`run_dir/eval/<folder>/stage<s>_overall.csv`, `val_overall.csv`: folder "policy" for MJX,
    "policy-mujoco" for native MuJoCo), or None where there is none.
    """
    if result is not None:
        rows = result["stages"][stage]["overall"]
    else:
        from exojax.eval.protocol import stage_prefix

        path = Path(run_dir) / "eval" / folder / f"{stage_prefix(stage)}_overall.csv"
        if not path.is_file():
            return None
        rows = read_csv(path)
    return {str(r["joint"]): float(r["mae_deg_mean"]) for r in rows}
