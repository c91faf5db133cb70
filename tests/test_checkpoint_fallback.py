"""Damaged checkpoints: fallback to the newest intact step, clear errors, no asyncio noise (tiny pytrees, no env)."""

from __future__ import annotations

import logging
import sys
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from exojax.agents.ddpg import checkpoint as ck


@struct.dataclass
class Tiny:
    """The parts of a TrainState that save / restore touch."""

    params: dict
    buffer: dict
    iteration: jax.Array


def _state(i: int) -> Tiny:
    return Tiny(params={f"w{k}": jnp.full((64,), float(i)) for k in range(4)}, buffer={"b": jnp.arange(8.0) + i},
                iteration=jnp.asarray([i], jnp.int32))


def _corrupt(step_dir: Path) -> None:
    """Truncate every array data file of the step's state (a write cut short by a crash or a full disk)."""
    files = [f for f in (step_dir / "state").rglob("*") if f.is_file() and f.parent.name == "d"]
    assert files
    for f in files:
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


@pytest.fixture
def ckdir(tmp_path: Path) -> Path:
    d = tmp_path / "checkpoints"
    for i in (1, 2, 3):
        ck.save(d, _state(i), keep=3)
    return d


def test_corrupt_newest_falls_back_with_one_warning_line(ckdir: Path):
    _corrupt(ckdir / "3")
    warnings: list[str] = []
    state, meta = ck.restore(ckdir, _state(0), warn=warnings.append)
    assert int(state.iteration[0]) == 2 and meta["step"] == 2
    assert np.array_equal(np.asarray(state.buffer["b"]), np.arange(8.0) + 2)
    assert len(warnings) == 1 and "\n" not in warnings[0]
    assert str(ckdir / "3") in warnings[0] and "corrupt" in warnings[0] and str(ckdir / "2") in warnings[0]
    assert "tensorstore_spec" not in warnings[0]
    with pytest.raises(ValueError, match="corrupt"):  # an explicit step is that step or nothing
        ck.restore(ckdir, _state(0), step=3)


def test_default_warning_goes_to_stderr(ckdir: Path, capsys):
    for f in (ckdir / "3" / "state").rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.unlink()  # data files deleted
    ck.restore(ckdir, _state(0))
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("warning:") and str(ckdir / "3") in err


def test_no_intact_checkpoint_lists_every_step_folder(ckdir: Path, caplog):
    for s in (1, 2, 3):
        _corrupt(ckdir / str(s))
    (ckdir / "1" / "_CHECKPOINT_METADATA").write_text("garbage")  # orbax logs an absl error for this one
    with caplog.at_level(logging.INFO), pytest.raises(ValueError, match="no intact checkpoint") as info:
        ck.restore(ckdir, _state(0), warn=lambda m: pytest.fail(f"unexpected warning {m}"))
    assert all(str(ckdir / str(s)) in str(info.value) for s in (1, 2, 3))
    assert not [r for r in caplog.records if r.name == "absl"]


def test_set_aside_moves_newer_steps_out_of_the_managers_view(ckdir: Path):
    _corrupt(ckdir / "3")
    _, meta = ck.restore(ckdir, _state(0), warn=lambda m: None)
    assert ck.set_aside(ckdir, meta["step"]) == [ckdir / "3.corrupt"]
    assert ck.latest_step(ckdir) == 2
    ck.save(ckdir, _state(3), keep=3)  # the resumed run saves step 3 again
    assert ck.latest_step(ckdir) == 3 and (ckdir / "3.corrupt").is_dir()


def test_orbax_noise_is_silenced(monkeypatch, caplog):
    seen: list[object] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_value))
    with caplog.at_level(logging.WARNING, logger="absl"), ck._quiet_orbax():
        logging.getLogger("absl").error("Failed to json parse Metadata file")
    assert not [r for r in caplog.records if r.name == "absl"]
    closed = RuntimeError("Event loop is closed")
    other = RuntimeError("something else")
    for exc in (closed, other):  # as a tensorstore callback reports them, after the restore returned
        sys.unraisablehook(types.SimpleNamespace(exc_value=exc, exc_type=RuntimeError, exc_traceback=None,
                                                 err_msg=None, object=None))
    assert seen == [other]


def test_env_shards_come_from_the_metadata_or_the_stored_arrays_of_an_older_checkpoint(tmp_path: Path):
    import json

    d = tmp_path / "checkpoints"
    state = Tiny(params={"w": jnp.zeros((2, 5))}, buffer={"b": jnp.zeros((2, 3))}, iteration=jnp.asarray([4, 4]))
    ck.save(d, state)
    assert ck.env_shards(d) == 2
    meta_file = d / "4" / "meta" / "metadata"  # a checkpoint written before the count was recorded
    meta = json.loads(meta_file.read_text())
    del meta["env_shards"]
    meta_file.write_text(json.dumps(meta))
    assert "env_shards" not in ck.load_meta(d) and ck.env_shards(d) == 2


def test_state_only_restore_skips_the_buffer(ckdir: Path):
    """`buffer=False` reads the state item alone: a step whose buffer is damaged still gives its params."""
    files = [f for f in (ckdir / "3" / "buffer").rglob("*") if f.is_file() and f.parent.name == "d"]
    assert files
    for f in files:
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    template = _state(0)
    state, meta = ck.restore(ckdir, template, buffer=False)
    assert meta["step"] == 3 and int(state.iteration[0]) == 3
    assert np.array_equal(np.asarray(state.params["w0"]), np.full((64,), 3.0))
    assert state.buffer is template.buffer  # not read: the template's own
    with pytest.raises(ValueError, match="corrupt"):  # reading the buffer too finds the damage
        ck.restore(ckdir, template, step=3)
