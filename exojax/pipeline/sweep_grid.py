"""`exojax sweep`'s members: seeds (`--seeds`) x a grid of sweepable hyperparameters (`--grid`).

No jax import here.
"""

from __future__ import annotations

import itertools
from typing import Any, Sequence

from exojax.config import ConfigError


def parse_seeds(text: str) -> list[int]:
    """'0-7' -> 0..7; '0,3,5' -> [0, 3, 5]; '4' -> [4]; ranges and lists mix ('0-2,9')."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (None, None)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                seeds += list(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except (TypeError, ValueError):
            raise ConfigError(f"--seeds {text!r}: expected e.g. 0-7, 0,3,5 or 4 (non-negative integers)") from None
    if not seeds or any(s < 0 or s >= 2**32 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds {text!r}: need distinct non-negative integers below 2^32")
    return seeds


def sweepable_keys() -> list[str]:
    """The grid keys a sweep accepts (agent.<field> for every ddpg.SWEEPABLE field)."""
    from exojax.agents.ddpg.config import SWEEPABLE

    return [f"agent.{k}" for k in SWEEPABLE]


def parse_grid(items: Sequence[str], agent: Any) -> list[tuple[str, list[float]]]:
    """['agent.actor_lr=1e-3,3e-4'] -> [('actor_lr', [0.001, 0.0003])], validated against `agent`.

    A key that is not sweepable (it would change the compiled program: widths, num_envs,
    env settings, ...) fails with the list of the sweepable ones.
    """
    import dataclasses

    allowed = sweepable_keys()
    out: list[tuple[str, list[float]]] = []
    seen: set[str] = set()
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,... (e.g. agent.actor_lr=1e-3,3e-4)")
        key, raw = (s.strip() for s in item.split("=", 1))
        full = key if key.startswith("agent.") else f"agent.{key}"
        if full not in allowed:
            known = {f.name for f in dataclasses.fields(agent)}
            what = "is not sweepable: it changes the compiled program (run separate `exojax train` runs for it)" \
                if full.split(".", 1)[1] in known or not key.startswith("agent.") else "is not an agent setting"
            raise ConfigError(f"--grid {key} {what}; sweepable: {', '.join(allowed)}")
        name = full.split(".", 1)[1]
        if name in seen:
            raise ConfigError(f"--grid {key} is given twice")
        seen.add(name)
        if name not in agent.sweepable:
            raise ConfigError(f"--grid {key}: the smoothness terms are compiled only when the base config turns them "
                              f"on; add --set agent.{name}=<value > 0> (any value: the grid replaces it)")
        try:
            values = [float(v) for v in raw.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(f"--grid {item!r}: values must be numbers separated by commas") from None
        if not values or len(set(values)) != len(values):
            raise ConfigError(f"--grid {item!r}: need one or more distinct values")
        for v in values:
            try:
                agent.replace(**{name: v})
            except ValueError as err:
                raise ConfigError(f"--grid {key}={v:g}: {err}") from None
        out.append((name, values))
    return out


def members_of(seeds: Sequence[int], grid: Sequence[tuple[str, Sequence[float]]]) -> list[dict[str, Any]]:
    """Members in order grid point (outer) x seed (inner): {member, seed, point, hparams}."""
    names = [k for k, _ in grid]
    points = list(itertools.product(*[v for _, v in grid])) if grid else [()]
    out = []
    for p, values in enumerate(points):
        for s in seeds:
            out.append({"member": len(out), "seed": int(s), "point": p, "hparams": dict(zip(names, values))})
    return out
