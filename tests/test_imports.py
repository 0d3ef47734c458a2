"""Every module of the layers below training and serving imports on its own, first, in a fresh
interpreter: no import cycle depends on which module a user happens to import first."""

import pkgutil
import subprocess
import sys

import alphaspace

ABOVE = ("alphaspace.train", "alphaspace.serve", "alphaspace.policies", "alphaspace.evaluation")
ABOVE += ("alphaspace.demo", "alphaspace.cli", "alphaspace.decoding.qwen2")


def test_each_lower_module_imports_first_on_its_own():
    names = [
        info.name
        for info in pkgutil.walk_packages(alphaspace.__path__, "alphaspace.")
        if not info.name.startswith(ABOVE)
    ]
    assert {"alphaspace.tokens", "alphaspace.tasks.pick_place", "alphaspace.planner"} <= set(names)
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\n"
    # One interpreter per module, several at once.
    processes = [subprocess.Popen([sys.executable, "-c", code, name], stderr=subprocess.PIPE) for name in names]
    failures = {}
    for name, process in zip(names, processes, strict=True):
        _, err = process.communicate(timeout=120)
        if process.returncode:
            failures[name] = err.decode().strip().splitlines()[-1]
    assert not failures, failures


def _import_graph() -> dict[str, set[str]]:
    """Which ``alphaspace`` module imports which, at module level or inside a function (a lazy import
    counts), ``TYPE_CHECKING`` blocks aside; ``from package import module`` is an edge to the module."""
    import ast
    from pathlib import Path

    root = Path(alphaspace.__file__).parent
    paths = {}
    for path in root.rglob("*.py"):
        parts = ["alphaspace", *path.relative_to(root).with_suffix("").parts]
        paths[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {name: set() for name in paths}

    def visit(name: str, node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found = [f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in paths]
            graph[name].update(found if len(found) == len(node.names) else [node.module, *found])
        elif isinstance(node, ast.Import):
            graph[name].update(a.name for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(name, child)

    for name, path in paths.items():
        visit(name, ast.parse(path.read_text()))
    return {name: {n for n in found if n in paths and n != name} for name, found in graph.items()}


def test_no_module_imports_one_that_imports_it_back():
    """No import circle, lazy imports included: the modules that reach one another (the strongly
    connected parts of the import graph) are one module each."""
    graph = _import_graph()
    reach: dict[str, set[str]] = {}
    for start in graph:
        seen, todo = set(), [start]
        while todo:
            for following in graph[todo.pop()] - seen:
                seen.add(following)
                todo.append(following)
        reach[start] = seen
    circles = sorted(
        {tuple(sorted(n for n in graph if n in reach[m] and m in reach[n])) for m in graph if m in reach[m]}
    )
    assert not circles, circles
    assert (
        "alphaspace.tasks.kinds" not in reach["alphaspace.lines"]
        and "alphaspace.planner" not in reach["alphaspace.tasks"]
    )
