"""`exojax data`: list the gait patterns (table of ROM, knee peak, stride time) and plot a set."""

from __future__ import annotations

import argparse
from pathlib import Path

from exojax.config import ConfigError

HELP = "list the gait pattern sets (ROM, knee peak, stride time) and plot them"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `exojax data`."""
    parser.add_argument(
        "--folder",
        type=Path,
        action="append",
        help="a pattern set folder to show instead of the shipped sets (repeatable)",
    )
    parser.add_argument(
        "--set",
        dest="set_name",
        default=None,
        help="only this shipped set (desired | desired_trials | baseline | unseen); with --plot default desired",
    )
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="write a figure of one set to OUT.png")


def format_table(pattern_sets) -> str:
    """Plain-text table of every pattern: set, name, class, stride, ROM per joint, knee peak."""
    header = ("set", "name", "speed class", "stride s", "hip ROM", "knee ROM", "ankle ROM", "knee peak")
    rows = []
    for ps in pattern_sets:
        for p in ps:
            rom = p.rom_deg
            rows.append(
                (ps.set, p.name, p.speed_class, f"{p.stride_time_s:.3f}", f"{rom[0]:.1f}", f"{rom[1]:.1f}",
                 f"{rom[2]:.1f}", f"{p.knee_peak_deg:.1f}")
            )
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    numeric = [False, False, False, True, True, True, True, True]

    def line(cells) -> str:
        return "  ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in zip(cells, widths, numeric)).rstrip()

    out = [line(header), line(["-" * w for w in widths])]
    out += [line(r) for r in rows]
    out.append("(angles in degrees; ROM = max - min over the cycle)")
    return "\n".join(out)


def plot_set(pattern_set, out: Path) -> None:
    """Hip, knee and ankle vs % gait cycle of every pattern of one set (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from exojax.gait.pattern import JOINTS

    # Group means by speed class (paper Figs 3, 5); single-subject curves by subject.
    def key(p) -> str:
        return p.subject if p.statistic == "subject" else p.speed_class

    groups = list(dict.fromkeys(key(p) for p in pattern_set))
    cmap = plt.get_cmap("viridis" if len(groups) > 1 else "tab10")
    colour = {c: cmap(i / max(len(groups) - 1, 1)) for i, c in enumerate(groups)}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharex=True)
    pct = np.arange(101)
    for ax, j, joint in zip(axes, range(3), JOINTS):
        for p in pattern_set:
            style = {"mean": "-", "mean-1sd": ":", "mean+1sd": ":", "subject": "-"}[p.statistic]
            lw = 2.0 if p.statistic == "mean" else 1.0
            label = key(p) if p.statistic in ("mean", "subject") else None
            ax.plot(pct, p.angles_deg[:, j], style, color=colour[key(p)], lw=lw, label=label)
        ax.set_title(f"{joint} ({'dorsiflexion' if joint == 'ankle' else 'flexion'} +)")
        ax.set_xlabel("% gait cycle (heel strike to heel strike)")
        ax.set_xlim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("angle (deg)")
    handles, labels = axes[0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    axes[2].legend(uniq.values(), uniq.keys(), fontsize=8, loc="best")
    fig.suptitle(f"{pattern_set.set}: {len(pattern_set)} patterns ({pattern_set.folder})", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Print the pattern table; with --plot, write the figure of one set."""
    from exojax.gait.pattern import SET_NAMES, load_set

    if args.set_name is not None and args.set_name not in SET_NAMES:
        # load_set would read an unknown name as a folder path and only say it does not exist.
        raise ConfigError(f"--set {args.set_name!r}: no such pattern set; valid sets: {', '.join(SET_NAMES)} "
                          "(use --folder for a folder of your own)")
    if args.folder:
        sets = [load_set(f) for f in args.folder]
    elif args.set_name:
        sets = [load_set(args.set_name)]
    else:
        sets = [load_set(s) for s in SET_NAMES]
    print(format_table(sets))
    if args.plot is not None:
        if args.folder:
            target = sets[0]
        else:
            target = load_set(args.set_name or "desired")
        plot_set(target, args.plot)
        print(f"figure of {target.set} ({len(target)} patterns) -> {args.plot}")
    return 0
