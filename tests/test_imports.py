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
