"""The README's commands run as written: every ``alphaspace`` line parses against the real CLI (its
subcommand, options and ``key=value`` overrides), every line runs from the project's virtual
environment, and every path a command reads is in the repository or written by the demo or an
earlier command. (``tests/readme_smoke.py`` runs them, at small sizes, in CI.)"""

from __future__ import annotations

import ast

import pytest

from alphaspace.errors import AlphaSpaceError
from readme_commands import ALPHASPACE, PROGRAMS, README, commands, python_blocks, reads_and_writes, unwritten_reads


def refusals(text: str | None = None) -> list[str]:
    """The README's lines that the CLI or the config refuses, with the reason."""
    found = []
    for command in commands(text):
        try:
            reads_and_writes(command)
        except SystemExit:
            found.append(f"README line {command.line}: the CLI refuses {command.text!r}")
        except AlphaSpaceError as error:
            found.append(f"README line {command.line}: {error}")
    return found


def test_the_readme_has_the_main_chain():
    names = {c.alphaspace_args[0] for c in commands() if c.alphaspace_args}
    assert {"generate", "validate", "train", "rl", "rejection", "scene", "plan", "eval", "serve", "render"} <= names
    assert python_blocks()


def test_every_alphaspace_line_parses_against_the_real_cli(capsys):
    assert refusals() == []


def test_every_line_runs_from_the_virtual_environment():
    outside = [c for c in commands() if not (c.program.startswith(".venv/bin/") or c.program in PROGRAMS)]
    assert [f"README line {c.line}: {c.program}" for c in outside] == []


def test_every_path_read_was_written_before():
    assert unwritten_reads(commands()) == []


def test_the_python_blocks_are_python():
    for line, code in python_blocks():
        ast.parse(code, filename=f"README.md:{line}")


@pytest.mark.parametrize(
    ("right", "wrong", "complaint"),
    [
        ("--checkpoint demo-output/model", "--checkpoint demo-output/data", "demo-output/data is read"),
        ("dataset=data/published", "dataset=data/publish", "data/publish is read"),
        ("--scene scene.json", "--scene my-scene.json", "my-scene.json is read"),
    ],
)
def test_a_wrong_path_turns_the_check_red(right, wrong, complaint):
    text = README.read_text()
    assert right in text
    assert any(complaint in message for message in unwritten_reads(commands(text.replace(right, wrong, 1))))


@pytest.mark.parametrize(
    ("right", "wrong"),
    [
        (f"{ALPHASPACE} eval --suite hard", f"{ALPHASPACE} eval --suites hard"),  # an unknown option
        ("dataset=data/published output_dir", "datasets=data/published output_dir"),  # an unknown config key
        (f"{ALPHASPACE} scene", f"{ALPHASPACE} scenes"),  # an unknown subcommand
    ],
)
def test_a_wrong_command_turns_the_check_red(right, wrong, capsys):
    text = README.read_text()
    assert right in text
    assert refusals(text.replace(right, wrong, 1))
