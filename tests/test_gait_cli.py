"""`exojax data`: the table, the figure, a user's folder and a broken folder."""

from __future__ import annotations

import shutil
from pathlib import Path

from exojax.cli import main
from exojax.paths import datasets_dir


def test_table_lists_every_pattern(capsys) -> None:
    assert main(["data"]) == 0
    out = capsys.readouterr().out
    for col in ("set", "name", "speed class", "stride s", "hip ROM", "knee ROM", "ankle ROM", "knee peak"):
        assert col in out
    for name in ("natural_mean", "ST03_v50", "opensim_gait10dof_subject01_R"):
        assert name in out
    row = next(line for line in out.splitlines() if line.split()[1:2] == ["natural_mean"])
    assert row.split()[2] == "natural" and 50 < float(row.split()[-1]) < 75


def test_plot_and_user_folder(tmp_path: Path, capsys) -> None:
    png = tmp_path / "fig" / "desired.png"
    assert main(["data", "--plot", str(png), "--set", "desired"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    mine = tmp_path / "mine"
    shutil.copytree(datasets_dir() / "unseen", mine)
    assert main(["data", "--folder", str(mine), "--plot", str(tmp_path / "mine.png")]) == 0
    out = capsys.readouterr().out
    assert "mine" in out and "ST03_v50" not in out and (tmp_path / "mine.png").is_file()


def test_broken_folder_is_a_clear_error(tmp_path: Path, capsys) -> None:
    mine = tmp_path / "mine"
    shutil.copytree(datasets_dir() / "unseen", mine)
    (mine / "AB06_v110.csv").unlink()
    assert main(["data", "--folder", str(mine)]) == 2
    err = capsys.readouterr().err
    assert "AB06_v110.csv does not exist" in err and "index.csv, line 2" in err


def test_unknown_set_lists_the_valid_names(capsys) -> None:
    assert main(["data", "--set", "foo"]) == 2
    err = capsys.readouterr().err
    assert "--set 'foo'" in err
    for name in ("desired", "desired_trials", "baseline", "unseen"):
        assert name in err
