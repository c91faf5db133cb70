"""The agent benchmark's pieces that need no timing: the reference runner's error path, the grid rows."""

from __future__ import annotations

import argparse
import sys

import pytest

from exojax.bench import agent


def test_reference_without_rejax_names_the_python_and_script():
    # This interpreter has no rejax: the runner must fail loudly, naming what it ran.
    with pytest.raises(ValueError, match=r"rejax_reference\.py failed \(exit 1\)"):
        agent.run_reference(sys.executable, envs=1, width=8, batch=8, steps=16)
    with pytest.raises(ValueError, match="cannot import rejax"):
        agent.check_reference(sys.executable)
    with pytest.raises(ValueError, match="cannot run it"):
        agent.check_reference("/nonexistent/python")


@pytest.mark.slow  # minutes of compile and rollouts; -m slow runs it
def test_grid_rows_and_utd():
    parser = argparse.ArgumentParser()
    agent.add_arguments(parser)
    args = parser.parse_args(["--tasks", "pendulum", "--widths", "16", "--batches", "8", "--envs", "4",
                              "--algos", "td3", "--iterations", "20", "--layers", "2"])
    rows = [line for line in agent.run_grid(args, log=lambda *_: None).splitlines() if line.startswith("| exojax")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].split("|")[1:-1]]
    assert cells[1:7] == ["td3", "pendulum", "16", "8", "4", "1/4"]
    assert float(cells[7].replace(",", "")) > 0
