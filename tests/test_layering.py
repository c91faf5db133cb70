"""The package's import graph follows docs/architecture.md: no cycles, no upward imports.

Every `import` and `from ... import` in every module counts, also the ones inside functions
(the CLI imports its subcommands lazily, but a lazy import is still a dependency).
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "exojax"

# docs/architecture.md: each layer uses only the ones before it.
LAYERS = ("gait", "sim", "agents", "eval", "pipeline", "cli")
# `exojax.bench` measures every layer: it sits with the command line.
RANK = {**{name: i for i, name in enumerate(LAYERS)}, "bench": LAYERS.index("cli")}


def module_name(path: Path) -> str:
    """exojax/sim/env.py -> exojax.sim.env; exojax/gait/__init__.py -> exojax.gait."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the package by its dotted name."""
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules `name` imports (a `from pkg import sub` of a submodule counts as pkg.sub)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: len(name.split(".")) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # `import exojax.sim.env.X` style: the longest module prefix
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


@functools.cache
def graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports."""
    mods = modules()
    known = set(mods)
    return {name: imports(name, path, known) for name, path in mods.items()}


def rank(name: str) -> int | None:
    """The layer of a module, or None for the modules beside the layers (config, experiment, ...)."""
    parts = name.split(".")
    return RANK.get(parts[1]) if len(parts) > 1 else None


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(g[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def effective_rank(name: str, g: dict[str, set[str]], seen: frozenset[str] = frozenset()) -> int:
    """A module's layer; for a module beside the layers, the highest layer it reaches (-1: none)."""
    r = rank(name)
    if r is not None:
        return r
    reach = [effective_rank(t, g, seen | {name}) for t in g[name] if t not in seen]
    return max(reach, default=-1)


def test_the_graph_sees_lazy_and_relative_imports():
    g = graph()
    assert "exojax.sim.env" in g["exojax.eval.rollout"]  # a module-level import
    assert "exojax.sim.env_config" in g["exojax.experiment"]  # an import inside a function
    assert "exojax.gait.pattern" in g["exojax.gait"]  # the package's own __init__


def test_the_checks_find_a_cycle_and_a_reach_through_a_side_module():
    g = {"exojax.a": {"exojax.b"}, "exojax.b": {"exojax.a"}, "exojax.experiment": {"exojax.agents.x"},
         "exojax.agents.x": set(), "exojax.sim.y": {"exojax.experiment"}}
    assert cycles(g) == [["exojax.a", "exojax.b"]]
    assert effective_rank("exojax.experiment", g) == LAYERS.index("agents") > rank("exojax.sim.y")


def test_no_import_cycles():
    found = cycles(graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_no_layer_imports_a_later_layer():
    g = graph()
    bad = []
    for name, targets in sorted(g.items()):
        r = rank(name)
        if r is None:
            continue
        for t in sorted(targets):
            rt = effective_rank(t, g)
            if rt > r:
                via = "" if rank(t) is not None else f" (which reaches the {LAYERS[rt]} layer)"
                bad.append(f"{name} imports {t}{via}")
    order = " -> ".join(LAYERS)
    assert not bad, f"imports against the layer order {order}:\n" + "\n".join(bad)


def test_the_agents_and_the_gait_package_do_not_import_upward():
    g = graph()
    bad = [f"{n} imports {t}" for n, ts in sorted(g.items()) for t in sorted(ts)
           if (n.startswith(("exojax.sim", "exojax.gait")) and t.startswith("exojax.agents"))
           or (n.startswith("exojax.gait") and t.startswith("exojax.sim"))]
    assert not bad, "\n".join(bad)


def test_the_generic_agent_does_not_import_the_simulator():
    # `exojax.agents` trains any brax Env: the exo model and env stay out of it.
    g = graph()
    bad = [f"{n} imports {t}" for n, ts in sorted(g.items()) if n.startswith("exojax.agents")
           for t in sorted(ts) if t.startswith("exojax.sim")]
    assert not bad, "\n".join(bad)
