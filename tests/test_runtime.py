import json
import os
import subprocess
import sys

from alphaspace.runtime import PROCESS_DEFAULTS, configure_process

_NAMES = sorted(PROCESS_DEFAULTS)
_REPORT = f"import json, os; print(json.dumps({{name: os.environ.get(name) for name in {_NAMES!r}}}))"


def _clean_run(code: str) -> dict:
    environ = {k: v for k, v in os.environ.items() if k not in PROCESS_DEFAULTS}
    done = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_importing_the_package_leaves_the_environment_alone():
    modules = "alphaspace.cli, alphaspace.sim, alphaspace.train.sft, alphaspace.policies, alphaspace.demo"
    seen = _clean_run(f"import {modules}; {_REPORT}")
    assert seen == dict.fromkeys(PROCESS_DEFAULTS)


def test_the_command_sets_the_process_defaults_first():
    run = "import alphaspace.cli as c\ntry:\n    c.main(['generate', '--help'])\nexcept SystemExit:\n    pass\n"
    code = run + _REPORT
    assert _clean_run(code) == PROCESS_DEFAULTS


def test_configure_process_keeps_what_the_user_set():
    environ = {"MUJOCO_GL": "osmesa"}
    assert configure_process(environ) == {"OMP_WAIT_POLICY": "PASSIVE"}
    assert environ == {"MUJOCO_GL": "osmesa", "OMP_WAIT_POLICY": "PASSIVE"}
    assert configure_process(environ) == {}
