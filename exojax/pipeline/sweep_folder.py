"""A sweep folder's settings and the rules that keep sweeps from clobbering each other.

`DIR/sweep.toml` holds the shared resolved config and `DIR/run.json` the sweep's other
settings (seeds, grid, stages, evaluate, ensemble) and status. A new sweep goes into an
empty or missing folder, or into a folder that holds the same sweep, not complete (which
is then continued); `--resume DIR` continues an incomplete sweep exactly as configured.
Anything else is refused, naming the folder and the differing setting. No jax import here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from exojax.config import ConfigError
from exojax.experiment import ExperimentConfig, load_experiment
from exojax.pipeline import runs


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep: the shared config, its members and what happens after training."""

    cfg: ExperimentConfig
    seeds: tuple[int, ...]
    grid: tuple[tuple[str, tuple[float, ...]], ...]
    stages: tuple[int | str, ...]
    evaluate: bool
    ensemble: bool

    def settings(self) -> dict[str, Any]:
        """The run.json fields of the settings beside sweep.toml."""
        return {"seeds": list(self.seeds), "grid": {k: list(v) for k, v in self.grid}, "stages": list(self.stages),
                "evaluate": self.evaluate, "ensemble": self.ensemble}

    def diff(self, other: "SweepSpec") -> list[str]:
        """The settings that differ from `other`'s, as 'setting: ours -> theirs' (CLI option names)."""
        out = runs.config_diff(self.cfg, other.cfg)
        names = {"seeds": "--seeds", "grid": "--grid", "stages": "--stages", "evaluate": "evaluate (--no-eval)",
                 "ensemble": "--ensemble"}
        mine, theirs = self.settings(), other.settings()
        out += [f"{names[k]}: {mine[k]!r} -> {theirs[k]!r}" for k in names if mine[k] != theirs[k]]
        return out


def read_spec(folder: Path) -> tuple[SweepSpec, dict[str, Any]]:
    """(spec, run.json) of a sweep folder; ConfigError / FileNotFoundError naming the folder when it is none."""
    if not folder.is_dir():
        raise FileNotFoundError(f"sweep folder {folder} does not exist")
    if not (folder / runs.SWEEP_CONFIG).is_file():
        hint = (f" (it holds a training run: continue it with `exojax train --resume {folder}`)"
                if (folder / runs.CONFIG).is_file() else "")
        raise ConfigError(f"{folder} is not an exojax sweep folder ({runs.SWEEP_CONFIG} missing){hint}")
    info = runs.read_run_json(folder)
    missing = [k for k in ("seeds", "grid", "stages", "members") if k not in info]
    if missing:
        raise ConfigError(f"{folder / runs.RUN_JSON} lacks the sweep settings {', '.join(missing)}: {folder} is not "
                          "a sweep folder this exojax can continue")
    cfg = load_experiment(folder / runs.SWEEP_CONFIG)
    grid = tuple((k, tuple(float(x) for x in v)) for k, v in info["grid"].items())
    spec = SweepSpec(cfg=cfg, seeds=tuple(int(s) for s in info["seeds"]), grid=grid,
                     stages=tuple(info["stages"]), evaluate=bool(info.get("evaluate", True)),
                     ensemble=bool(info.get("ensemble", False)))
    return spec, info


def open_for_resume(folder: Path, version: str) -> SweepSpec:
    """The spec of the incomplete sweep in `folder` (`exojax sweep --resume`); refuses a complete or foreign one."""
    spec, info = read_spec(folder)
    runs.check_version(spec.cfg, folder / runs.SWEEP_CONFIG, version)
    if info.get("status") == "complete":
        raise ConfigError(f"{folder} holds a complete sweep: nothing to resume (start a new sweep with --out "
                          "NEW_FOLDER)")
    return spec


def claim(out: Path, spec: SweepSpec, version: str) -> bool:
    """Whether `out` already holds this same sweep, not complete (then it is continued); refuses anything else.

    An empty or missing folder takes a new sweep (False). A folder with other files, another
    sweep (the differing settings are listed) or this sweep complete raises RunFolderError.
    """
    if out.exists() and not out.is_dir():
        raise runs.RunFolderError(f"--out {out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return False
    if not (out / runs.SWEEP_CONFIG).is_file():
        raise runs.RunFolderError(f"--out {out} is not empty and holds no exojax sweep ({runs.SWEEP_CONFIG} "
                                  "missing); refusing to write into it: choose an empty or new folder")
    try:
        old, info = read_spec(out)
    except (ConfigError, ValueError) as err:
        raise runs.RunFolderError(f"--out {out} holds a sweep that cannot be read ({err}); refusing to overwrite "
                                  "it: choose another folder") from None
    diff = old.diff(spec)
    if diff:
        shown = "; ".join(diff[:6]) + (f"; ... ({len(diff)} settings)" if len(diff) > 6 else "")
        raise runs.RunFolderError(f"--out {out} already holds a different sweep ({shown}); refusing to overwrite "
                                  f"it: choose another folder, or continue that sweep with `exojax sweep --resume "
                                  f"{out}`")
    if info.get("status") == "complete":
        raise runs.RunFolderError(f"--out {out} already holds this sweep, complete; refusing to overwrite it: "
                                  "choose another folder")
    runs.check_version(old.cfg, out / runs.SWEEP_CONFIG, version)
    return True
