"""The package layout: imports flow one way.

problems -> reductions -> formulations/codegen -> integrators -> reference ->
solution -> analysis -> solving -> verification, studies -> report, cli.

The import graph of every module of ``servodae`` -- imports inside functions
included -- must have no cycle; and the public API is explicit.
"""

from __future__ import annotations

import ast
from pathlib import Path

import servodae

SRC = Path(servodae.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        tree = ast.parse(path.read_text())
        typing_only = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and getattr(block.test, "id", getattr(block.test, "attr", "")) == "TYPE_CHECKING"
            for stmt in block.body
            for n in ast.walk(stmt)
        }
        for node in ast.walk(tree):
            if id(node) in typing_only:  # annotations only: not imported at run time
                continue
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if not target.startswith("servodae"):
                    continue
                targets.append(target)
                targets += [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
            elif isinstance(node, ast.Import):
                targets += [a.name for a in node.names if a.name.startswith("servodae")]
            for target in targets:
                # a module outside a package imports that package's __init__ first
                parts = target.split(".")
                for k in range(2, len(parts) + 1):
                    anc = ".".join(parts[:k])
                    if anc in mods and anc != mod and not (mod.startswith(anc + ".") and k < len(parts)):
                        graph[mod].add(anc)
                if target == "servodae" and mod != "servodae":
                    graph[mod].add("servodae")
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n) :] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_cycle():
    cycle = _cycle(_graph())
    assert cycle is None, " -> ".join(cycle)


def test_cycle_detector_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_public_api_is_explicit():
    assert "__all__" in vars(servodae)
    for name in servodae.__all__:
        assert not name.startswith("_") and hasattr(servodae, name), name
    # names that appear in public signatures are exported
    for name in ("Integrator", "Formulation", "Solution", "DAE", "CraneProblem", "ServoProblem", "METHOD_SPECS", "Status"):
        assert name in servodae.__all__, name
