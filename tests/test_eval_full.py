"""Full-protocol evaluation (slow: 400 + 1120 MJX episodes per controller), run with -m slow."""

from __future__ import annotations

import csv

import pytest

from exojax.eval.run import evaluate
from exojax.sim.env_config import EnvConfig


@pytest.mark.slow
def test_full_protocol_pd_writes_paper_sized_tables(tmp_path):
    summary = evaluate(EnvConfig(), tmp_path / "pd", stages=(1, 2), controller="pd", seed=0)
    assert summary["stages"][1]["episodes"] == 400 and summary["stages"][2]["episodes"] == 1120
    for stage in (1, 2):
        with (tmp_path / "pd" / f"stage{stage}_by_speed.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == 5 * 3  # 5 speed classes x 3 joints
        assert summary["stages"][stage]["failures"] == 0
        assert all(r["mae_deg_mean"] < 5.0 for r in summary["stages"][stage]["overall"])
