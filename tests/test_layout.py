"""The product's layering, read from its source: the runtime knows nothing of the robot or the lab,
nothing at run time imports the lab, and no product modules import each other in a cycle.

Every import counts, a function's lazy one and a TYPE_CHECKING one included: a cycle hidden in a
function is still a cycle for whoever reads or moves the code."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

from tests.helpers import ROOT

PACKAGES = ("stack", "services", "schemas", "lab")
RUNTIME_MESSAGES = {"Event", "RunInfo", "TelemetryBatch"}  # schemas.messages' types the runtime itself sends


def within(module: str, package: str) -> bool:
    return module == package or module.startswith(f"{package}.")


def modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(path: Path, known: set[str]) -> list[tuple[str, set[str]]]:
    """(module, names taken from it) for each product module this file imports."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, set()) for alias in node.names if alias.name in known]
        elif isinstance(node, ast.ImportFrom) and node.module is not None and node.level == 0:
            names = {alias.name for alias in node.names}
            subs = {f"{node.module}.{n}" for n in names} & known  # `from stack import keys`: the module stack.keys
            out += [(m, set()) for m in subs]
            if node.module in known and names - {m.rsplit(".", 1)[1] for m in subs}:
                out.append((node.module, names))
    return out


def graph() -> tuple[nx.DiGraph, dict[str, list[tuple[str, set[str]]]]]:
    mods = modules()
    known = set(mods)
    edges = {m: imports(p, known) for m, p in mods.items()}
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    g.add_edges_from((m, dep) for m, deps in edges.items() for dep, _ in deps if dep != m)
    return g, edges


def test_the_runtime_imports_no_service_no_lab_and_no_robot_message():
    _, edges = graph()
    wrong = []
    for mod, deps in edges.items():
        if not within(mod, "stack"):
            continue
        for dep, names in deps:
            if within(dep, "services") or within(dep, "lab"):
                wrong.append(f"{mod} imports {dep}")
            elif dep == "schemas.messages" and names - RUNTIME_MESSAGES:
                wrong.append(f"{mod} imports {', '.join(sorted(names - RUNTIME_MESSAGES))} from {dep}")
    assert not wrong, wrong


def test_nothing_that_runs_imports_the_lab():
    _, edges = graph()
    wrong = [
        f"{m} imports {d}" for m, deps in edges.items() if not within(m, "lab") for d, _ in deps if within(d, "lab")
    ]
    assert not wrong, wrong


def test_no_import_cycle_among_product_modules():
    g, _ = graph()
    assert g.number_of_edges() > 100, "the scan found the imports"  # so that an empty graph cannot pass
    cycles = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    assert not cycles, cycles
