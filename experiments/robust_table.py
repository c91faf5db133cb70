"""Nominal against randomised training on the robustness grid: docs/results/robust/comparison.md.

Reads the committed grids (`robust_overall.csv`) of the policies trained without and with
`[env.randomize]`, one folder per seed, and their Stage 1 / validation / Stage 2 tables:

    docs/results/robust/nominal/seed<k>/      experiments/torque.toml, seeds 0-2
    docs/results/robust/randomized/seed<k>/   experiments/randomized.toml, seeds 0-2
    docs/results/torque/ + docs/results/torque_seeds/members/*/   their stage tables (nominal)
    docs/results/randomized/members/*/                              (randomised)

For each condition kind the degradation of a seed is the mean, over the kind's off-nominal
levels and the three joints, of (MAE at the level - that seed's MAE at the nominal level);
a kind counts as "less" when the randomised mean is below the nominal mean by more than the
larger of their SDs over seeds, "more" in the mirror case, else "tie".

    python experiments/robust_table.py [--check]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from exojax.gait import JOINTS
from exojax.tabular import markdown_table, read_csv

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
OUT = RESULTS / "robust" / "comparison.md"
POLICIES = ("nominal", "randomized")
STAGE_FOLDERS = {
    "nominal": ("torque", "torque_seeds/members/*"),
    "randomized": ("randomized/members/*",),
}
STAGES = (("1", "Stage 1"), ("val", "validation"), ("2", "Stage 2"))


def nominal_level(unit: str) -> float:
    """The unperturbed level of a condition: scales ("x") 1, delays, noise and gains 0."""
    return 1.0 if unit == "x" else 0.0


def read_grid(folder: Path) -> dict[tuple[str, float], dict[str, float]]:
    """{(condition, level): {joint: MAE deg}} of one robust_overall.csv."""
    grid: dict[tuple[str, float], dict[str, float]] = {}
    for r in read_csv(folder / "robust_overall.csv"):
        grid.setdefault((r["condition"], float(r["level"])), {})[r["joint"]] = float(r["mae_deg_mean"])
    return grid


def seed_folders(policy: str) -> list[Path]:
    """The grid folders of one policy's seeds, in seed order."""
    folders = sorted((RESULTS / "robust" / policy).glob("seed*"), key=lambda p: int(p.name[4:]))
    if not folders:
        raise SystemExit(f"{RESULTS / 'robust' / policy} holds no seed<k> folders")
    return folders


def units(folder: Path) -> dict[str, str]:
    """{condition: unit} from a grid's robust_settings.json."""
    import json

    return {c: v["unit"] for c, v in json.loads((folder / "robust_settings.json").read_text())["conditions"].items()}


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample SD (0 for one value)."""
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def fmt(values: list[float]) -> str:
    """'m ± sd' over seeds, 2 decimals."""
    m, s = mean_sd(values)
    return f"{m:.2f} ± {s:.2f}"


def degradation(grid: dict, condition: str, nominal: float) -> float:
    """Mean over off-nominal levels and joints of MAE minus the seed's nominal MAE."""
    base = grid[(condition, nominal)]
    diffs = [grid[(c, lv)][j] - base[j] for (c, lv) in grid if c == condition and lv != nominal for j in JOINTS]
    return statistics.fmean(diffs)


def level_mae(grid: dict, condition: str, nominal: float) -> float:
    """Mean MAE over the kind's off-nominal levels and the joints (what a user of the policy sees there)."""
    return statistics.fmean(grid[(c, lv)][j] for (c, lv) in grid if c == condition and lv != nominal for j in JOINTS)


def stage_values(policy: str, stage: str) -> list[dict[str, float]] | None:
    """Per seed {joint: MAE} of a stage's overall table, or None when a seed lacks it."""
    folders = [f for pattern in STAGE_FOLDERS[policy] for f in sorted(RESULTS.glob(pattern))]
    out = []
    for f in folders:
        path = f / f"stage{stage}_overall.csv" if stage != "val" else f / "val_overall.csv"
        if not path.is_file():
            return None
        out.append({r["joint"]: float(r["mae_deg_mean"]) for r in read_csv(path)})
    return out or None


def table(rows: list[dict[str, str]], columns: list[str]) -> list[str]:
    """A Markdown table of dict rows in the given column order."""
    return markdown_table(columns, [[r[c] for c in columns] for r in rows])


def build() -> str:
    """The whole comparison.md text."""
    grids = {p: [read_grid(f) for f in seed_folders(p)] for p in POLICIES}
    unit = units(seed_folders("nominal")[0])
    conditions = list(dict.fromkeys(c for c, _ in grids["nominal"][0]))
    n = {p: len(grids[p]) for p in POLICIES}
    lines = ["# Nominal and randomised training on the robustness grid", "",
             f"Made by `python experiments/robust_table.py` from `robust/nominal/seed*` ({n['nominal']} seeds, "
             f"`experiments/torque.toml`) and `robust/randomized/seed*` ({n['randomized']} seeds, "
             "`experiments/randomized.toml`). MAE in degrees, mean ± SD over seeds of each seed's mean over the "
             "grid's 15 episodes per level.", "",
             "## The nominal protocols", ""]
    rows = []
    for stage, label in STAGES:
        for p in POLICIES:
            vals = stage_values(p, stage)
            if vals is not None:
                rows.append({"stage": label, "policy": p, "seeds": str(len(vals)),
                             **{j: fmt([v[j] for v in vals]) for j in JOINTS}})
    lines += table(rows, ["stage", "policy", "seeds", *JOINTS]) + [""]
    lines += ["## Degradation per condition kind", "",
              "Degradation: mean over the kind's off-nominal levels and the three joints of (MAE at the level - "
              "the seed's nominal MAE); `less`: the randomised policy degrades less by more than one SD. "
              "MAE there: the mean MAE itself over those levels and joints, the error a user would see.", ""]
    rows, verdicts = [], []
    for c in conditions:
        nom = nominal_level(unit[c])
        d = {p: [degradation(g, c, nom) for g in grids[p]] for p in POLICIES}
        (mn, sn), (mr, sr) = mean_sd(d["nominal"]), mean_sd(d["randomized"])
        verdict = "less" if mr < mn - max(sn, sr) else "more" if mr > mn + max(sn, sr) else "tie"
        verdicts.append(verdict)
        a = {p: [level_mae(g, c, nom) for g in grids[p]] for p in POLICIES}
        rows.append({"condition": c, "degradation nominal": fmt(d["nominal"]),
                     "degradation randomized": fmt(d["randomized"]), "randomized degrades": verdict,
                     "MAE there nominal": fmt(a["nominal"]), "MAE there randomized": fmt(a["randomized"])})
    lines += table(rows, ["condition", "degradation nominal", "degradation randomized", "randomized degrades",
                          "MAE there nominal", "MAE there randomized"]) + [""]
    lines += [f"Kinds where the randomised policy degrades less: {verdicts.count('less')} of {len(conditions)}; "
              f"more: {verdicts.count('more')}; ties: {verdicts.count('tie')}.", ""]
    lines += ["## Every level (hip / knee / ankle)", ""]
    rows = []
    for (c, lv) in grids["nominal"][0]:
        rows.append({"condition": c, "level": f"{lv:g} {unit[c]}",
                     **{p: " / ".join(fmt([g[(c, lv)][j] for g in grids[p]]) for j in JOINTS) for p in POLICIES}})
    lines += table(rows, ["condition", "level", *POLICIES])
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check compare) docs/results/robust/comparison.md; the exit status."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="exit 1 when the committed file differs")
    a = p.parse_args(argv)
    text = build()
    if a.check:
        if not OUT.is_file() or OUT.read_text() != text:
            print(f"{OUT} is stale: run python experiments/robust_table.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
