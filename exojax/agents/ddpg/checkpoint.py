"""Orbax checkpoints of the whole `TrainState` (networks, targets, optimiser states,
normaliser, keys, counters, env state, replay buffer unless opted out) plus JSON metadata,
and optional named extra pytrees beside the state (e.g. the best parameters so far of a run
that exports its best checkpoint: `save(..., extras=)`, `load_extra`).

Leaves are saved as host numpy arrays keyed by their flattening order and restored into a
template state of the same structure (`init` with the same env, config and devices), so
any pytree the env uses (MJX data, brax State) round-trips. Orbax writes to a temporary
folder and renames it when complete (atomic); the last `keep` steps are kept. `restore`
without a step takes the newest intact checkpoint (a damaged newer one, e.g. cut short by a
crash or a full disk, is skipped with a one-line warning naming its folder). Under
jax.distributed every process calls `save` and `restore` on the same folder: orbax writes
each process's shards of the global arrays there (one checkpoint of the whole state) and
reads back the shards each process holds.
"""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from exojax.agents.ddpg.loop import iteration_of
from exojax.agents.ddpg.state import TrainState
from exojax.config import ConfigError, to_dict
from exojax.parallel import agreed, barrier


def _dir(directory: str | Path) -> Path:
    return Path(directory).absolute()


def _multi() -> bool:
    """Several processes: leaves stay global jax arrays (orbax writes and reads each process's shards)."""
    return jax.process_count() > 1


def _together(name: str) -> None:
    """Several processes: wait for all, so that every one sees the folder in the same state (orbax's own
    barriers inside a save or a restore must be reached in the same order by every process)."""
    barrier(f"exojax checkpoint {name}")


def _manager(directory: Path, keep: int | None = None, create: bool = False) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=create, enable_async_checkpointing=False)
    return ocp.CheckpointManager(directory, options=options)


def _leaves(tree: Any) -> dict[str, np.ndarray]:
    # Zero-size leaves (e.g. MJX contact arrays of a model without contacts) are left out:
    # orbax cannot write them, and the template restores them exactly.
    leaves = jax.tree.leaves(tree) if _multi() else [np.asarray(x) for x in jax.tree.leaves(jax.device_get(tree))]
    return {f"{i:05d}": x for i, x in enumerate(leaves) if x.size > 0}


def latest_step(directory: str | Path) -> int | None:
    """Newest saved step (the state's iteration count) in `directory`, or None."""
    d = _dir(directory)
    # Several processes: process 0's answer, else one that looks after another created the folder disagrees
    if not agreed(d.is_dir()):
        return None
    with _quiet_orbax():
        step = agreed(-1 if (s := _manager(d).latest_step()) is None else s)
    return None if step < 0 else step


def save(directory: str | Path, state: TrainState, *, config: Any = None, metrics: list[dict[str, Any]] | None = None,
         keep: int = 3, save_buffer: bool = True, extras: dict[str, Any] | None = None,
         extra_meta: dict[str, Any] | None = None) -> Path:
    """Save `state` under its iteration count; returns the step folder.

    extras: named pytrees of arrays saved beside the state (read back with `load_extra`);
    extra_meta: JSON-able values kept in the metadata under "extra".
    """
    d = _dir(directory)
    step = iteration_of(state)
    main = _leaves(state.replace(buffer=None))
    items: dict[str, Any] = {"state": ocp.args.StandardSave(main)}
    if save_buffer:
        items["buffer"] = ocp.args.StandardSave(_leaves(state.buffer))
    for name, tree in (extras or {}).items():
        items[f"extra_{name}"] = ocp.args.StandardSave(_leaves(tree))
    meta = {"format": "exojax-ddpg-checkpoint", "version": 1, "step": step, "has_buffer": save_buffer,
            "env_shards": int(np.shape(state.iteration)[0]),
            "config": to_dict(config) if config is not None else None,
            "metrics": [{k: _jsonable(v) for k, v in row.items()} for row in (metrics or [])],
            "extras": sorted(extras or {}), "extra": {k: _jsonable(v) for k, v in (extra_meta or {}).items()}}
    items["meta"] = ocp.args.JsonSave(meta)
    mgr = _manager(d, keep=keep, create=True)
    mgr.save(step, args=ocp.args.Composite(**items), force=True)
    mgr.wait_until_finished()
    mgr.close()
    return d / str(step)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def restore(directory: str | Path, template: TrainState, *, step: int | None = None,
            warn: Callable[[str], None] | None = None, buffer: bool = True) -> tuple[TrainState, dict]:
    """Load a checkpoint into the structure (and devices) of `template`; returns (state, meta).

    Without `step`, the newest intact checkpoint: a damaged newer one is skipped with a
    one-line warning through `warn` (default: stderr). Without a saved buffer, or with
    `buffer=False` (export, fine-tuning: the replay buffer is most of a checkpoint's bytes and
    they need none of it), the template's buffer is kept. Raises FileNotFoundError / ValueError
    naming the path when missing or unreadable (every step folder, when none is intact).
    """
    d = _dir(directory)
    _together("restore")
    if not d.is_dir():
        raise FileNotFoundError(f"checkpoint folder {d} does not exist")
    with _quiet_orbax():
        steps = sorted(_manager(d).all_steps(), reverse=True)
    if step is not None and step not in steps:
        raise FileNotFoundError(f"no checkpoint step {step} in {d}")
    if not steps:
        raise FileNotFoundError(f"no checkpoint in {d}")
    targets = {"state": _targets(template.replace(buffer=None)), "buffer": _targets(template.buffer)}
    step, meta, loaded = _read_newest_intact(d, [step] if step is not None else steps, warn or _warn, targets,
                                             buffer)
    where = d / str(step)
    state = _fill(template.replace(buffer=None), loaded["state"], where, "state")
    buf = _fill(template.buffer, loaded["buffer"], where, "buffer") if "buffer" in loaded else template.buffer
    return state.replace(buffer=buf), meta


def _targets(template: Any) -> dict[str, Any]:
    """The template's leaves as abstract arrays on its devices (each process reads its own shards); a leaf
    without devices (a `jax.eval_shape` template) is read whole onto this process's first device."""
    whole = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    leaves = jax.tree.leaves(template)
    return {f"{i:05d}": jax.ShapeDtypeStruct(t.shape, t.dtype, sharding=getattr(t, "sharding", None) or whole)
            for i, t in enumerate(leaves) if np.prod(t.shape) > 0}


def _read_newest_intact(d: Path, steps: list[int], warn: Callable[[str], None],
                        targets: dict[str, Any], buffer: bool) -> tuple[int, dict, dict]:
    """(step, meta, arrays) of the first readable step of `steps`; warns about the damaged ones before it."""
    bad: list[str] = []
    for step in steps:
        try:
            meta, loaded = _read(d, step, targets, buffer)
        except ValueError as err:
            bad.append(str(err))
            continue
        if bad:
            warn(f"warning: {'; '.join(bad)}; restored the newest intact checkpoint, {d / str(step)}")
        return step, meta, loaded
    if len(bad) == 1:
        raise ConfigError(bad[0])
    raise ConfigError(f"no intact checkpoint in {d}: " + "; ".join(bad))


def _read(d: Path, step: int, targets: dict[str, Any], buffer: bool = True) -> tuple[dict, dict]:
    """(meta, arrays) of one step; ValueError naming its folder when any part it reads is damaged.

    targets: per item ("state", "buffer"), the abstract arrays to read into (`_targets`);
    the buffer is read only with `buffer` and when the step saved one.
    """
    where = d / str(step)
    with _quiet_orbax():
        mgr = _manager(d)
        try:
            meta = mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
            items = {"state": ocp.args.StandardRestore(targets["state"])}
            if buffer and meta.get("has_buffer"):
                items["buffer"] = ocp.args.StandardRestore(targets["buffer"])
            loaded = mgr.restore(step, args=ocp.args.Composite(**items))
        except Exception as err:  # orbax raises many types for damaged files
            raise ConfigError(f"checkpoint {where} is unreadable or corrupt ({type(err).__name__}: "
                              f"{_first_line(err)})") from None
        finally:
            mgr.close()
    return meta, loaded


def _first_line(err: Exception, limit: int = 120) -> str:
    # tensorstore appends a kilobyte of JSON spec to its messages: keep the readable head.
    text = str(err).split(" [tensorstore_spec=")[0].splitlines()[0] if str(err) else ""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _warn(message: str) -> None:
    print(message, file=sys.stderr)


class _DropOrbaxLogs(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return False


@contextlib.contextmanager
def _quiet_orbax() -> Iterator[None]:
    """Within the block orbax's absl log records are dropped and abandoned reads stay silent.

    A damaged checkpoint makes orbax log every file it fails on and, when one read fails,
    the others finish on an asyncio loop that is already closed, each printing an "Event
    loop is closed" traceback. The failure is reported once, by the caller, instead.
    """
    _ignore_closed_loop_callbacks()
    logger, quiet = logging.getLogger("absl"), _DropOrbaxLogs()
    logger.addFilter(quiet)
    try:
        yield
    finally:
        logger.removeFilter(quiet)


def _ignore_closed_loop_callbacks() -> None:
    """Chain a sys.unraisablehook that drops only RuntimeError('Event loop is closed')."""
    previous = sys.unraisablehook
    if getattr(previous, "_exojax_closed_loop", False):
        return

    def hook(unraisable: Any) -> None:
        exc = unraisable.exc_value
        if isinstance(exc, RuntimeError) and str(exc) == "Event loop is closed":
            return  # a read orbax abandoned, completing after its loop closed: nothing to report
        previous(unraisable)

    hook._exojax_closed_loop = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


def set_aside(directory: str | Path, above: int) -> list[Path]:
    """Rename the step folders newer than `above` to `<step>.corrupt`; returns the new paths.

    A resumed run restored from an older step than the newest on disk: the newer (damaged)
    folders would otherwise count as the newest checkpoints, be kept over fresh ones, and
    collide with the steps the run saves again.
    """
    d = _dir(directory)
    _together("set aside")
    with _quiet_orbax():
        newer = [s for s in _manager(d).all_steps() if s > above]
    moved = []
    if jax.process_index() != 0:  # process 0 renames them; the others wait until it has
        _together("set aside done")
        return moved
    for s in sorted(newer):
        target = d / f"{s}.corrupt"
        n = 1
        while target.exists():
            n += 1
            target = d / f"{s}.corrupt-{n}"
        (d / str(s)).rename(target)
        moved.append(target)
    _together("set aside done")
    return moved


def _fill(template: Any, saved: dict[str, Any], where: Path, part: str) -> Any:
    leaves, treedef = jax.tree.flatten(template)
    needed = [i for i, t in enumerate(leaves) if np.prod(t.shape) > 0]
    if sorted(saved) != [f"{i:05d}" for i in needed]:
        raise ConfigError(f"checkpoint {where}: {part} has {len(saved)} arrays, this train state needs "
                          f"{len(needed)} (different env, config or code version?)")
    out = []
    for i, t in enumerate(leaves):
        if np.prod(t.shape) == 0:
            out.append(t)
            continue
        v = saved[f"{i:05d}"]
        if tuple(v.shape) != tuple(t.shape) or v.dtype != t.dtype:
            raise ConfigError(f"checkpoint {where}: {part} array {i} is {v.dtype}{list(v.shape)}, expected "
                              f"{t.dtype}{list(t.shape)} (different config or device count?)")
        out.append(v if _multi() else jax.device_put(np.asarray(v), t.sharding))
    return jax.tree.unflatten(treedef, out)


def load_meta(directory: str | Path, step: int | None = None) -> dict:
    """The JSON metadata (config, metrics history, extras) of a checkpoint."""
    d = _dir(directory)
    with _quiet_orbax():
        mgr = _manager(d)
        try:
            step = mgr.latest_step() if step is None else step
            if step is None:
                raise FileNotFoundError(f"no checkpoint in {d}")
            return mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        finally:
            mgr.close()


def env_shards(directory: str | Path, step: int | None = None) -> int:
    """How many env shards a checkpoint's train state was split into: its metadata's `env_shards`, or for a
    checkpoint written before that was recorded, the stored leading axis of its state's arrays."""
    d = _dir(directory)
    meta = load_meta(d, step)
    if "env_shards" in meta:
        return int(meta["env_shards"])
    where = d / str(meta["step"]) / "state"
    with _quiet_orbax():
        stored = ocp.StandardCheckpointer().metadata(where.resolve()).item_metadata.tree
    shapes = [v.shape for v in jax.tree.leaves(stored, is_leaf=lambda x: hasattr(x, "shape")) if len(v.shape)]
    if not shapes:
        raise ConfigError(f"checkpoint {where.parent}: no array in its state says how many env shards it holds")
    return int(shapes[0][0])


def load_extra(directory: str | Path, step: int, name: str, template: Any) -> Any:
    """The extra pytree `name` saved with checkpoint `step`, as host numpy arrays in `template`'s structure.

    Raises FileNotFoundError when that checkpoint has no such extra, ValueError naming the
    folder when it does not fit `template` or is unreadable.
    """
    d = _dir(directory)
    where = d / str(step)
    with _quiet_orbax():
        mgr = _manager(d)
        try:
            meta = mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
            if name not in meta.get("extras", []):
                raise FileNotFoundError(f"checkpoint {where} holds no {name!r} (extras: {meta.get('extras', [])})")
            item = f"extra_{name}"
            saved = mgr.restore(step, args=ocp.args.Composite(**{item: ocp.args.StandardRestore()}))[item]
        except FileNotFoundError:
            raise
        except Exception as err:  # orbax raises many types for damaged files
            raise ValueError(f"checkpoint {where}: {name!r} is unreadable ({type(err).__name__}: "
                             f"{_first_line(err)})") from None
        finally:
            mgr.close()
    # template leaves: arrays or jax.ShapeDtypeStruct (anything with shape and dtype)
    leaves, treedef = jax.tree.flatten(template)
    spec = [(tuple(t.shape), np.dtype(t.dtype)) for t in leaves]
    if sorted(saved) != [f"{i:05d}" for i, (shape, _) in enumerate(spec) if np.prod(shape) > 0]:
        raise ValueError(f"checkpoint {where}: {name!r} has {len(saved)} arrays, expected {len(leaves)}")
    out = []
    for i, (shape, dtype) in enumerate(spec):
        if np.prod(shape) == 0:
            out.append(np.zeros(shape, dtype))
            continue
        v = np.asarray(saved[f"{i:05d}"])
        if v.shape != shape or v.dtype != dtype:
            raise ValueError(f"checkpoint {where}: {name!r} array {i} is {v.dtype}{list(v.shape)}, expected "
                             f"{dtype}{list(shape)}")
        out.append(v)
    return jax.tree.unflatten(treedef, out)

