"""`exojax bench [physics|env|agent|all]`: speed figures as Markdown tables."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

HELP = "benchmarks: MJX physics vs native MuJoCo, env and training steps/s (Markdown tables)"

# section -> module exposing run(quick, timeout, log) -> str (see exojax/bench/__init__.py)
SECTIONS: dict[str, str] = {
    "physics": "exojax.bench.physics",
    "env": "exojax.bench.env",
    "agent": "exojax.bench.agent",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Section choice, --quick, per-measurement timeout, optional Markdown output file."""
    parser.add_argument("section", nargs="?", default="all", choices=[*SECTIONS, "all"],
                        help="which benchmark to run (default: all)")
    parser.add_argument("--quick", action="store_true", help="fewer batch sizes and steps")
    parser.add_argument("--timeout", type=float, default=240.0, help="seconds per MJX measurement")
    parser.add_argument("--out", type=Path, default=None, help="also write the Markdown report here")
    parser.add_argument("--reference-python", default=None, metavar="PY",
                        help="agent section: a Python with rejax installed; adds rejax TD3 rows at the "
                             "reference setting (docs/benchmarks.md)")


def run(args: argparse.Namespace) -> int:
    """Run the chosen section(s)."""
    names = list(SECTIONS) if args.section == "all" else [args.section]
    reports = []
    for name in names:
        mod = importlib.import_module(SECTIONS[name])
        extra = {"reference_python": args.reference_python} if name == "agent" and args.reference_python else {}
        reports.append(mod.run(quick=args.quick, timeout=args.timeout, log=print, **extra))
        print()
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n\n".join(reports) + "\n")
        print(f"wrote {args.out}")
    return 0
