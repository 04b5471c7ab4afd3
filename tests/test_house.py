"""The house's layout (docs/architecture.md): what may import what.

- the contract (twin.protocol, but transport), the world (twin.world, but its node), the agent
  (robot_agent, but its node and its process shell, host) and the experiments
  (twin.experiments) import with no zenoh, viser, matplotlib or mcap: those are the shells'
  (and a figure's, at the moment it is drawn);
- no import cycle, between files or between the packages, function-level imports included; the
  contract imports nothing else of ours;
- no module is over 400 lines, no function over 60 unless it is a table.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = ("twin", "robot_agent", "dashboard", "bench")
#: the packages, lowest first: each may import those before it, never one after it
LAYERS = ("twin.protocol", "twin.world", "robot_agent", "twin.experiments", "dashboard",
          "twin.launch", "bench")  # fmt: skip
BLOCKED = ("zenoh", "viser", "matplotlib", "mcap")
#: the shells: the modules that put the core on the bus (or drive the process), left out
SHELLS = (
    "twin.protocol.transport",
    "twin.world.node",
    "twin.world.node_commands",
    "twin.world.node_lockstep",
    "robot_agent.node",
    "robot_agent.host",
    "robot_agent.__main__",
)


def _modules() -> dict[str, Path]:
    """Every module of ours, by dotted name (a package by its own name)."""
    mods = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        if rel.parts[0] not in OURS:
            continue
        name = ".".join(rel.with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = path
    return mods


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the modules of ours it imports, wherever in the file (functions included)."""

    def resolve(target: str) -> str | None:
        parts = target.split(".")
        while parts:
            if ".".join(parts) in modules:
                return ".".join(parts)
            parts.pop()
        return None

    graph = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {resolve(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found |= {
                    resolve(f"{node.module}.{a.name}") or resolve(node.module) for a in node.names
                }
        found.discard(None)
        found.discard(name)
        graph[name] = found
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> str | None:
    for layer in LAYERS:
        if module == layer or module.startswith(layer + "."):
            return layer
    return None


def test_no_file_imports_another_in_a_circle():
    assert _cycles(_imports(_modules())) == []


def test_the_packages_import_downwards_only():
    graph = _imports(_modules())
    arrows = {}
    for a, bs in graph.items():
        for b in bs:
            la, lb = _layer(a), _layer(b)
            if la and lb and la != lb:
                arrows.setdefault((la, lb), []).append(f"{a} -> {b}")
    upwards = {k: v for k, v in arrows.items() if LAYERS.index(k[0]) < LAYERS.index(k[1])}
    assert upwards == {}
    packages = {la: {lb for (x, lb) in arrows if x == la} for la in LAYERS}
    assert _cycles(packages) == []


def test_the_contract_imports_nothing_else_of_ours():
    graph = _imports(_modules())
    out = {
        f"{a} -> {b}"
        for a, bs in graph.items()
        if _layer(a) == "twin.protocol"
        for b in bs
        if _layer(b) != "twin.protocol"
    }
    assert out == set()


def test_the_core_imports_without_transport_ui_plots_or_recordings():
    names = sorted(
        n
        for n in _modules()
        if _layer(n) in ("twin.protocol", "twin.world", "robot_agent", "twin.experiments")
        and n not in SHELLS
    )
    assert "twin.world.world" in names and "twin.experiments.lockstep" in names
    code = textwrap.dedent(f"""
        import importlib, importlib.abc, sys

        class Blocked(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {BLOCKED!r}:
                    raise ImportError(f"{{name}} is blocked")
                return None

        sys.meta_path.insert(0, Blocked())
        for name in {names!r}:
            importlib.import_module(name)
        leaked = sorted(m for m in sys.modules if m.split(".")[0] in {BLOCKED!r})
        assert not leaked, leaked
        print("imported", len({names!r}))
    """)
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert f"imported {len(names)}" in r.stdout


def test_no_module_is_over_400_lines():
    long = {
        name: n
        for name, path in _modules().items()
        if (n := len(path.read_text().splitlines())) > 400
    }
    assert long == {}


def _is_table(fn: ast.FunctionDef) -> bool:
    """A function that is a table: it returns one literal (list, tuple, dict) that takes up most
    of its lines (the paper's claims, a figure's rows)."""
    last = fn.body[-1]
    if not isinstance(last, ast.Return) or not isinstance(
        last.value, ast.List | ast.Tuple | ast.Dict
    ):
        return False
    return (last.end_lineno - last.lineno + 1) >= 0.6 * (fn.end_lineno - fn.lineno + 1)


def test_no_function_is_over_60_lines_unless_it_is_a_table():
    long = {}
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > 60 and not _is_table(node):
                    long[f"{name}.{node.name}"] = n
    assert long == {}
