"""The `exojax` command line: one subcommand per module; only the one that runs imports jax.

Each subcommand module exposes `HELP` (one line), `add_arguments(parser)` and
`run(args) -> int`. Modules keep jax imports inside `run`, so `exojax --help` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from exojax import __version__
from exojax.config import ConfigError
from exojax.devices import configure_host_devices, quiet_mjx_import

# name -> module implementing it.
COMMANDS: dict[str, str] = {
    "data": "exojax.gait.cli",
    "model": "exojax.sim.cli",
    "bench": "exojax.bench.cli",
    "evaluate": "exojax.eval.cli",
    "render": "exojax.eval.render",
    "train": "exojax.pipeline.train",
    "export": "exojax.pipeline.export",
    "sweep": "exojax.pipeline.sweep",
    "ensemble": "exojax.pipeline.ensemble",
    "finetune": "exojax.pipeline.finetune",
}


def _available() -> dict[str, object]:
    return {name: importlib.import_module(modname) for name, modname in COMMANDS.items()}


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(prog="exojax", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, mod in _available().items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `exojax` console script."""
    configure_host_devices()
    args = build_parser().parse_args(argv)
    if args.command not in ("data",):
        quiet_mjx_import()
    try:
        return int(args._run(args) or 0)
    except (ConfigError, FileNotFoundError, FileExistsError) as err:
        # Input errors are the user's to fix: say what and where, no traceback.
        print(f"exojax {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
