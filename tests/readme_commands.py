"""The README's commands as a newcomer reads them: every line of its ``bash`` blocks (continuations
joined, comments apart), what each ``alphaspace`` command reads and writes, and which lines a CPU
machine cannot run (GPU, API-key and vLLM lines, and the user's own files).

``tests/test_readme.py`` parses every line against the real CLI and follows the paths from one
command to the next; ``tests/readme_smoke.py`` runs the lines at small sizes.
"""

from __future__ import annotations

import re
import shlex
import subprocess
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
ALPHASPACE = ".venv/bin/alphaspace"
# What a README line may start with: the project's virtual environment, make targets and curl.
PROGRAMS = ("make", "curl")
# A trailing comment that says the line reads a file of the user's, which no README step writes.
YOUR_OWN = "your own file"
_FENCE = re.compile(r"^```(\w*)\s*$")
_ENV = re.compile(r"^[A-Z_][A-Z0-9_]*=")
_COMMENT = re.compile(r"\s#\s*(.*)$")
_EXITS = re.compile(r"\b(exits|exit) (\d+)\b")


@dataclass(frozen=True)
class Command:
    line: int  # where it starts in the README
    text: str  # as written, continuation lines joined
    words: list[str]  # shell words, without the comment
    comment: str
    env: dict[str, str] = field(default_factory=dict)

    @property
    def program(self) -> str:
        return self.words[0]

    @property
    def alphaspace_args(self) -> list[str] | None:
        """The arguments of the ``alphaspace`` command it runs, directly or under ``accelerate launch
        -m alphaspace.cli``; None for any other program."""
        if self.program == ALPHASPACE:
            return self.words[1:]
        if "-m" in self.words:
            at = self.words.index("-m")
            if self.words[at + 1 : at + 2] == ["alphaspace.cli"]:
                return self.words[at + 2 :]
        return None

    @property
    def exits(self) -> set[int]:
        """The exit statuses the line's comment allows: "# exits 3: ..." only 3, "# exit 3 if ..."
        0 or 3; else 0."""
        found = _EXITS.search(self.comment)
        if found is None:
            return {0}
        return {int(found[2])} if found[1] == "exits" else {0, int(found[2])}

    def aside(self) -> str | None:
        """Why a CPU machine without keys or servers of others does not run this line, or None."""
        if self.program.endswith(("/accelerate", "/vllm")):
            return "a GPU line"
        if self.program.endswith("/pip"):
            return "an install for the GPU machines (make setup installs the rest)"
        if any(value in ("...", "") for value in self.env.values()):
            return "needs an API key"
        if "--vllm-base" in self.words:
            return "needs a vLLM server"
        if YOUR_OWN in self.comment:
            return "reads the user's own file"
        if self.program == "make":
            return "a make target (the smoke step runs the demo at a small size instead)"
        return None


def code_blocks(text: str | None = None) -> list[tuple[str, int, list[str]]]:
    """Each fenced block as (language, the line after its fence, its lines)."""
    lines = (README.read_text() if text is None else text).splitlines()
    blocks, current, language, start = [], None, "", 0
    for number, line in enumerate(lines, 1):
        fence = _FENCE.match(line)
        if fence and current is None:
            current, language, start = [], fence.group(1), number + 1
        elif line.startswith("```") and current is not None:
            blocks.append((language, start, current))
            current = None
        elif current is not None:
            current.append(line)
    return blocks


def commands(text: str | None = None) -> list[Command]:
    """Every command line of the README's ``bash`` blocks, in order: a line ending in a backslash,
    or inside an open quote, goes on in the next."""
    found = []
    for language, start, lines in code_blocks(text):
        if language != "bash":
            continue
        pending, first = "", start
        for offset, line in enumerate(lines):
            if not pending:
                first = start + offset
            pending += line
            if pending.endswith("\\"):
                pending = pending[:-1]
                continue
            try:
                words = shlex.split(pending, comments=True)
            except ValueError:  # an open quote: the next line goes on with it
                pending += "\n"
                continue
            comment = _COMMENT.search(pending)
            env = {}
            while words and _ENV.match(words[0]):
                key, _, value = words.pop(0).partition("=")
                env[key] = value
            if words:
                found.append(Command(first, pending.strip(), words, comment.group(1) if comment else "", env))
            pending = ""
    return found


def python_blocks(text: str | None = None) -> list[tuple[int, str]]:
    """The README's ``python`` blocks as (first line, code)."""
    return [(start, "\n".join(lines)) for language, start, lines in code_blocks(text) if language == "python"]


# ---------------------------------------------------------------------------------------------
# What a command reads and writes


def _norm(path: str | Path) -> str:
    return str(PurePosixPath(str(path).rstrip("/")))


def demo_outputs(folder: str = "demo-output") -> set[str]:
    from alphaspace.demo import OUTPUTS

    return {_norm(f"{folder}/{name}") for name in OUTPUTS}


def tracked_files() -> set[str]:
    """The repository's own files and folders (what a fresh clone holds before any command runs)."""
    listed = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    files = set(listed.split())
    return files | {str(parent) for f in files for parent in PurePosixPath(f).parents if str(parent) != "."}


def in_repository(path: str, tracked: set[str]) -> bool:
    """Whether ``path`` (relative to the checkout, through its links) is one of the repository's files."""
    resolved = (REPO / path).resolve()
    return resolved.is_relative_to(REPO) and _norm(resolved.relative_to(REPO)) in tracked


def unwritten_reads(found: list[Command]) -> list[str]:
    """For each command in order, the paths it reads that neither the repository holds nor an earlier
    command (the demo included) wrote, unless it says they are the user's own: one message each."""
    tracked, written, missing = tracked_files(), set(), []
    for command in found:
        reads, writes = reads_and_writes(command)
        for path in sorted(reads):
            if not (in_repository(path, tracked) or is_written(path, written) or YOUR_OWN in command.comment):
                missing.append(f"README line {command.line}: {path} is read, but nothing before it writes it")
        written |= writes
    return missing


def reads_and_writes(command: Command) -> tuple[set[str], set[str]]:
    """The paths ``command`` reads and those it writes, from the real CLI's parse of its arguments
    and (train, rl, rejection) the config file with its overrides. Raises ``SystemExit`` for
    arguments the CLI refuses and ``ConfigError`` for overrides the config does not know."""
    words = command.words
    reads: set[str] = set()
    if command.program.endswith("/accelerate") and "--config_file" in words:
        reads.add(words[words.index("--config_file") + 1])
    if command.program.endswith("/vllm"):
        reads.add(words[2])
        if "--chat-template" in words:
            reads.add(words[words.index("--chat-template") + 1])
    if command.program == "make" and words[1:] == ["demo"]:
        return set(), demo_outputs()
    args = command.alphaspace_args
    if args is None:
        return {_norm(p) for p in reads}, set()
    from alphaspace.cli import build_parser

    parsed = build_parser().parse_args(args)
    writes: set[str] = set()
    name = parsed.command
    if name in ("train", "rl", "rejection"):
        config = _config(parsed)
        reads.add(str(parsed.config))
        reads.add(config.dataset)
        if name == "train":
            from alphaspace.train.model import PRESETS

            if config.model not in PRESETS:
                reads.add(config.model)
        else:
            reads.add(config.checkpoint)
        if name == "rejection":
            writes.add(str(parsed.out))
        else:
            writes.add(config.output_dir)
            if parsed.resume:
                reads.add(config.output_dir)
    elif name == "generate":
        writes.add(str(parsed.out))
    elif name == "validate":
        reads.add(str(parsed.path))
    elif name == "demo":
        writes |= demo_outputs(str(parsed.out))
    elif name in ("plan", "eval", "serve"):
        if getattr(parsed, "checkpoint", None):
            reads.add(str(parsed.checkpoint))
        if name == "plan":
            reads.add(str(parsed.scene))
        if name == "eval":
            from alphaspace.evaluation.suites import SUITES

            reads |= {suite for suite in parsed.suite if suite not in SUITES}
            if parsed.out:
                writes.add(str(parsed.out))
    elif name == "scene":
        writes |= {str(p) for p in (parsed.out, parsed.episode_out) if p}
    elif name == "render":
        writes.add(str(parsed.out))
        if parsed.episode:
            reads.add(str(parsed.episode))
    return {_norm(p) for p in reads}, {_norm(p) for p in writes}


def _config(parsed):  # type: ignore[no-untyped-def]
    """The resolved config of a parsed train / rl / rejection command, as the CLI builds it."""
    from alphaspace.train.config import RLConfig, TrainConfig, load_config

    overrides = list(parsed.overrides)
    for key in ("checkpoint", "dataset", "output_dir"):
        if getattr(parsed, key, None) is not None:
            overrides.append(f"{key}={getattr(parsed, key)}")
    if getattr(parsed, "smoke", False):
        from alphaspace.cli import SMOKE_OVERRIDES

        overrides = [*SMOKE_OVERRIDES, *overrides]
    cls = TrainConfig if parsed.command == "train" else RLConfig
    return load_config(REPO / parsed.config, overrides, cls=cls)


def is_written(path: str, written: set[str]) -> bool:
    """Whether ``path`` is one of ``written`` or lies inside one of them."""
    return any(path == w or path.startswith(w + "/") for w in written)
