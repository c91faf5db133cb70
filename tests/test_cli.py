"""`exojax` command-line handling that needs no training: --version, bad --config / --seed, SIGTERM."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

from exojax import __version__, cli
from exojax.pipeline import process_setup

TINY = Path(__file__).resolve().parents[1] / "experiments" / "tiny.toml"


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"exojax {__version__}\n"


def test_train_config_directory_is_a_clear_error(tmp_path: Path, capsys):
    assert cli.main(["train", "--config", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a directory" in err and str(tmp_path) in err and "Traceback" not in err


@pytest.mark.parametrize("seed", ["-1", str(2**32)])
def test_train_bad_seed_is_reported_as_the_option(tmp_path: Path, capsys, seed: str):
    out = tmp_path / "run"
    assert cli.main(["train", "--config", str(TINY), "--seed", seed, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--seed {seed}: must be in" in err and "--set" not in err, err
    assert not out.exists()


def test_every_subcommand_module_imports():
    # a subcommand whose module fails to import breaks `exojax` as a whole instead of vanishing
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sorted(sub.choices) == sorted(cli.COMMANDS)


def test_only_input_errors_are_reported_without_a_traceback(tmp_path: Path, monkeypatch, capsys):
    from exojax.config import ConfigError

    def fail(error: Exception):
        def fake_training(*args, **kwargs):
            raise error
        return fake_training

    from exojax.pipeline import run_folder_train

    monkeypatch.setattr(run_folder_train, "train_run_folder", fail(ConfigError("bad input, named")))
    assert cli.main(["train", "--config", str(TINY), "--out", str(tmp_path / "a")]) == 2
    assert "exojax train: error: bad input, named" in capsys.readouterr().err
    monkeypatch.setattr(run_folder_train, "train_run_folder", fail(ValueError("a bug")))
    with pytest.raises(ValueError, match="a bug"):  # not an input error: the traceback stays
        cli.main(["train", "--config", str(TINY), "--out", str(tmp_path / "b")])


def test_a_bad_option_value_is_an_input_error(tmp_path: Path, capsys):
    assert cli.main(["sweep", "--config", str(TINY), "--seeds", "x", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "--seeds 'x'" in err and "Traceback" not in err


def _sigterm_self() -> None:
    # Never send SIGTERM unhandled: that would end the test process itself.
    assert signal.getsignal(signal.SIGTERM) is process_setup._interrupt
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(5)  # the handler raises as soon as the signal arrives
    raise AssertionError("SIGTERM did not interrupt")


def test_sigterm_raises_keyboard_interrupt_inside_the_block_only():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with process_setup.sigterm_as_interrupt():
            _sigterm_self()
    assert signal.getsignal(signal.SIGTERM) is before
    # off the main thread no handler can be installed; the block still runs
    ran = []

    def in_thread() -> None:
        with process_setup.sigterm_as_interrupt():
            ran.append(signal.getsignal(signal.SIGTERM))

    t = threading.Thread(target=in_thread)
    t.start()
    t.join()
    assert ran == [before] and signal.getsignal(signal.SIGTERM) is before


def test_train_takes_the_interrupted_path_on_sigterm(tmp_path: Path, monkeypatch, capsys):
    from exojax.pipeline import run_folder_train

    def fake_training(*args, **kwargs):
        _sigterm_self()

    monkeypatch.setattr(run_folder_train, "train_run_folder", fake_training)
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(["train", "--config", str(TINY), "--out", str(tmp_path / "run")]) == 130
    assert signal.getsignal(signal.SIGTERM) is before


def test_render_refuses_bad_output_before_loading_anything(tmp_path: Path, monkeypatch, capsys):
    from matplotlib import animation

    run = tmp_path / "no-run"  # never read: the output is checked first
    assert cli.main(["render", str(run), "--out", str(tmp_path / "gait.avi")]) == 2
    assert "the suffix must be one of .mp4, .gif, .png" in capsys.readouterr().err
    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    assert cli.main(["render", str(run), "--out", str(tmp_path / "gait.mp4")]) == 2
    err = capsys.readouterr().err
    assert f"--out {tmp_path / 'gait.mp4'}: an .mp4 needs ffmpeg, which was not found" in err and ".gif" in err
    mine = tmp_path / "strip.png"
    mine.write_bytes(b"mine")
    assert cli.main(["render", str(run), "--out", str(mine)]) == 2
    assert "exists: pass --force to replace it" in capsys.readouterr().err and mine.read_bytes() == b"mine"
    assert cli.main(["render", str(run), "--out", str(tmp_path / "x.png")]) == 2
    assert f"{run / 'config.toml'} does not exist" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "gait.mp4").exists()


def test_render_controller_choices_are_the_evaluated_controllers():
    from exojax.eval import render
    from exojax.eval.controllers import NAMES

    import argparse

    parser = argparse.ArgumentParser()
    render.add_arguments(parser)
    action = next(a for a in parser._actions if a.dest == "controller")
    assert sorted(action.choices) == sorted(NAMES)
