"""Checkpoint save / restore of a run's TrainState through `ddpg.save` / `ddpg.restore`.

The exo env's MJX data holds zero-size arrays (no mocap bodies, no equality constraints,
no activations without muscles, ...), which orbax refuses to write ("Cannot save arrays
with zero size"). They carry no data, so they are left out of the checkpoint (replaced by
None, which pytrees skip) and put back from the restore template: the restored state is
still bitwise the saved one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax


def _is_none(x: Any) -> bool:
    return x is None


def strip_empty(tree: Any) -> Any:
    """`tree` with every zero-size array leaf replaced by None."""
    # by shape, so ShapeDtypeStruct templates (jax.eval_shape) strip the same leaves
    return jax.tree.map(lambda x: None if 0 in tuple(getattr(x, "shape", ())) else x, tree)


def refill_empty(template: Any, restored: Any) -> Any:
    """Put `template`'s leaves back wherever `restored` (a stripped tree) holds None."""
    leaves_t, treedef = jax.tree.flatten(template)
    leaves_r = jax.tree.leaves(restored, is_leaf=_is_none)
    if len(leaves_t) != len(leaves_r):
        raise ValueError(f"restored state has {len(leaves_r)} leaves, the template {len(leaves_t)}")
    return jax.tree.unflatten(treedef, [t if r is None else r for t, r in zip(leaves_t, leaves_r)])


def save(directory: str | Path, state: Any, **kwargs: Any) -> Path:
    """`ddpg.save` of `state` without its zero-size leaves (kwargs: config, metrics, keep, save_buffer)."""
    from exojax.agents import ddpg

    return ddpg.save(directory, strip_empty(state), **kwargs)


def restore(directory: str | Path, template: Any) -> tuple[Any, dict]:
    """`ddpg.restore` into `template` (zero-size leaves taken from it); returns (state, meta)."""
    from exojax.agents import ddpg

    stripped, meta = ddpg.restore(directory, strip_empty(template))
    return refill_empty(template, stripped), meta
