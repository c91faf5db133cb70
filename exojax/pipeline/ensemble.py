"""`exojax ensemble`: one policy from several trained runs, the mean of their actions.

    exojax ensemble SOURCE [SOURCE ...] --out DIR [--force] [--evaluate]

A SOURCE is a run folder (`config.toml` + an exported `policy/`) or a sweep folder (its
`members/<i>/` runs, in member order). The members must share the env and evaluation
settings (actions, dynamics and the protocol they are judged on); they may differ in seed
and agent settings, and in what they observe (`env.obs.*`, e.g. with and without the gait
phase) when one member's observation holds every other member's entries. DIR becomes an
evaluable folder: `config.toml` (that widest member's, with a header naming the ensemble),
`policy/` (manifest format `exojax-policy-ensemble`, each member's exported policy copied
unchanged under `policy/member_<i>/`), so `exojax evaluate DIR [--engine mujoco]` and
`exojax.policy.load(DIR/policy)` work as for a trained run.

Why: DDPG's errors on patterns outside its training set differ from seed to seed, so the
mean command of a few seeds is steadier than any single one (docs/results/README.md,
Ensembles). A sweep over seeds already trains the members as one program.

No jax import (the numpy loader checks the members).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from exojax import policy as np_policy
from exojax import policy_write
from exojax.config import ConfigError
from exojax.pipeline import runs

HELP = "combine trained runs (or a sweep's members) into one policy: the mean of their actions"
SHARED_PREFIXES = ("env.", "eval.")  # what every member must agree on
OBSERVATION_PREFIX = "env.obs."  # ... except what they observe, when their layouts nest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SOURCE [SOURCE ...] --out DIR [--force] [--evaluate]."""
    parser.add_argument("sources", type=Path, nargs="+", metavar="SOURCE",
                        help="run folders (config.toml + policy/) or sweep folders (members/<i>/)")
    parser.add_argument("--out", type=Path, required=True, help="the ensemble folder to write (config.toml, policy/)")
    parser.add_argument("--force", action="store_true", help="replace a different ensemble already in --out")
    parser.add_argument("--evaluate", action="store_true", help="then evaluate it (both stages, MJX)")


def member_runs(sources: list[Path]) -> list[Path]:
    """The run folders behind `sources`: a sweep folder expands into its members/<i>/ in member order."""
    out: list[Path] = []
    for src in sources:
        if not src.is_dir():
            raise FileNotFoundError(f"ensemble source {src} does not exist")
        members = src / runs.MEMBERS
        if not (src / runs.CONFIG).is_file() and members.is_dir():
            found = sorted((p for p in members.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))
            if not found:
                raise FileNotFoundError(f"{members} holds no member folders")
            out += found
        else:
            out.append(src)
    resolved = [p.resolve() for p in out]
    dupes = sorted({str(p) for p in resolved if resolved.count(p) > 1})
    if dupes:
        raise ConfigError(f"ensemble member given twice: {', '.join(dupes)}")
    if len(out) < 2:
        raise ConfigError(f"an ensemble needs at least 2 member runs, got {len(out)}")
    return out


def build(members: list[Path], folder: Path) -> dict[str, Any]:
    """Write the ensemble of the run folders `members` into `folder` (empty or missing); returns its manifest.

    The members may differ in what they observe (`env.obs.*`) when their observation layouts
    nest: the ensemble is then evaluated in the widest member's env (its config.toml), and
    each member reads its own entries from that observation.
    """
    cfgs = [runs.read_config(m) for m in members]
    for m, cfg in zip(members[1:], cfgs[1:]):
        diff = [d for d in runs.config_diff(cfgs[0], cfg) if d.startswith(SHARED_PREFIXES)
                and not d.startswith(OBSERVATION_PREFIX)]
        if diff:
            raise ConfigError(f"{m / runs.CONFIG}: env / eval settings differ from {members[0] / runs.CONFIG} "
                              f"({'; '.join(diff[:4])}): members of an ensemble must share them")
    pols = []
    for m in members:
        pol = np_policy.load(m / runs.POLICY)
        if isinstance(pol, np_policy.Ensemble):
            raise ConfigError(f"{m / runs.POLICY} is itself an ensemble: give its member runs instead")
        pols.append(pol)
    try:  # the members must combine (nested layouts, same actions): checked before anything is written
        combined = np_policy.Ensemble({}, pols)
    except ValueError as err:
        raise ConfigError(f"ensemble of {', '.join(map(str, members))}: {err}") from None
    wide = combined.widest
    names = [f"member_{i}" for i in range(len(members))]
    sources = [{"member": n, "run": str(m), "seed": c.seed, "experiment": c.name,
                "checkpoint": p.manifest.get("checkpoint")} for n, m, c, p in zip(names, members, cfgs, pols)]
    manifest = policy_write.ensemble_manifest(names, combined, sources)
    folder.mkdir(parents=True, exist_ok=True)
    policy = folder / runs.POLICY
    for n, m in zip(names, members):
        shutil.copytree(m / runs.POLICY, policy / n)
    policy_write.write_manifest(policy, manifest)
    seeds = ", ".join(str(c.seed) for c in cfgs)
    shared = "env and eval are every member's" if "observation_member" not in manifest else \
        "env and eval are every member's but env.obs, where this member observes the most"
    head = (f"# exojax ensemble of {len(members)} runs (seeds {seeds}), the mean of their actions; "
            "see policy/manifest.json.\n"
            f"# Below: member {wide}'s resolved config ({members[wide] / runs.CONFIG}); {shared}.\n")
    (folder / runs.CONFIG).write_text(head + (members[wide] / runs.CONFIG).read_text())
    return manifest


def _same_tree(a: Path, b: Path) -> bool:
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    return fa == fb and all((a / f).read_bytes() == (b / f).read_bytes() for f in fa)


def write_safely(sources: list[Path], out: Path, *, force: bool = False) -> str:
    """Build into a temporary folder beside `out`, then move it in: "written", "unchanged" or "replaced".

    An `out` holding anything else is refused without `force` (never overwritten silently);
    with `force` only its `config.toml` and `policy/` are replaced, its `eval/` results go
    (they describe the old ensemble).
    """
    members = member_runs(sources)
    if out.resolve() in {m.resolve() for m in members}:
        raise ConfigError(f"--out {out} is one of the ensemble's member runs")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".ensemble-", dir=out.parent))
    try:
        build(members, tmp)
        if not out.exists() or (out.is_dir() and not any(out.iterdir())):
            out.mkdir(parents=True, exist_ok=True)
            for name in (runs.CONFIG, runs.POLICY):
                (tmp / name).replace(out / name)
            return "written"
        if not out.is_dir():
            raise FileExistsError(f"{out} exists and is not a folder")
        have = out / runs.POLICY
        if (out / runs.CONFIG).is_file() and have.is_dir() and _same_tree(tmp / runs.POLICY, have) \
                and (out / runs.CONFIG).read_bytes() == (tmp / runs.CONFIG).read_bytes():
            return "unchanged"
        if not force:
            raise FileExistsError(f"{out} already holds something else (another run or ensemble); refusing to "
                                  "overwrite it: pass --force to replace its ensemble, or --out another folder")
        if not (out / runs.CONFIG).is_file() or not (have / "manifest.json").is_file() or \
                json.loads((have / "manifest.json").read_text()).get("format") != np_policy.ENSEMBLE_FORMAT:
            raise FileExistsError(f"{out} is not an ensemble folder: --force only replaces an ensemble")
        shutil.rmtree(have)
        shutil.rmtree(out / "eval", ignore_errors=True)
        (tmp / runs.POLICY).replace(have)
        (tmp / runs.CONFIG).replace(out / runs.CONFIG)
        return "replaced"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(args: argparse.Namespace) -> int:
    """Write the ensemble; with --evaluate, run both stages on it."""
    what = write_safely(list(args.sources), args.out, force=args.force)
    n = len(member_runs(list(args.sources)))
    print(f"ensemble of {n} runs {what}: {args.out / runs.POLICY}")
    if args.evaluate:
        from exojax.eval.run import evaluate_run

        summary = evaluate_run(args.out, stages=(1, 2))
        for stage, s in summary["stages"].items():
            mae = ", ".join(f"{r['joint']} {r['mae_deg_mean']:.2f}" for r in s["overall"])
            print(f"stage {stage}: {s['episodes']} episodes, MAE deg: {mae}")
    return 0
