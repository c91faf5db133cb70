"""The README's results block and docs/results/summary.md are what experiments/make_results.py makes
from the committed evaluation files (`--check`: exit 1 with a diff when either is stale), and
docs/results/robust/comparison.md is what experiments/robust_table.py makes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture()
def make_results():
    return _script("make_results")


def test_readme_and_summary_equal_make_results_output(make_results, capsys):
    assert make_results.main(["--check"]) == 0, capsys.readouterr().out


def test_check_reports_a_stale_readme_with_a_diff(make_results, tmp_path: Path, monkeypatch, capsys):
    readme = (REPO / "README.md").read_text()
    head, rest = readme.split(make_results.BEGIN, 1)
    block, tail = rest.split(make_results.END, 1)
    assert "| torque |" in block
    stale = block.replace("| torque |", "| torque (old) |", 1)
    (tmp_path / "README.md").write_text(head + make_results.BEGIN + stale + make_results.END + tail)
    monkeypatch.setattr(make_results, "ROOT", tmp_path)
    assert make_results.main(["--check"]) == 1
    out = capsys.readouterr().out
    assert "-| torque (old) |" in out and "README.md (committed)" in out and "stale" in out
    assert (tmp_path / "README.md").read_text().count("(old)") == 1  # --check writes nothing


def test_robust_comparison_equals_robust_table_output(tmp_path: Path, monkeypatch):
    robust_table = _script("robust_table")
    assert robust_table.main(["--check"]) == 0
    stale = tmp_path / "comparison.md"
    stale.write_text(robust_table.OUT.read_text().replace("less", "more", 1))
    monkeypatch.setattr(robust_table, "OUT", stale)
    assert robust_table.main(["--check"]) == 1
    assert "more" in stale.read_text()  # --check writes nothing
