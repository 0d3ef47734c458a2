"""Digests of what a refactoring must not change, to compare two commits.

    PYTHONPATH=<checkout>/src .venv/bin/python bench/behaviour_digest.py --out digest.json

* the dataset rows a seed gives (``dataset.make_sample`` for every kind schedule entry, three seeds
  and both profiles' encodings): one SHA-256 per seed over every row's JSON;
* the kinematic judge's verdict on the oracle's plan for every episode of every committed suite
  (requests that cannot be done aside);
* each committed suite file's SHA-256 and a rebuild's (``build_suite``).

``--as-format-5`` digests today's rows as prompt format 5 wrote them, to compare with a commit from
before format 6.

Two digests are equal when nothing of these changed: ``cmp a.json b.json``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
from pathlib import Path


def _suites_module():
    try:
        from alphaspace.evaluation import suites
    except ImportError:  # before the evaluation package had its name
        from alphaspace.bench import suites  # type: ignore[no-redef]
    return suites


# The compact prompt's first line of format 5, and what format 6 writes instead.
FORMAT_5_SYSTEM = (
    "Objects, tallest first, as shape, colour, cell, local cell, height. Answer with <think></think> and 7 steps."
)


def as_format_5(row: dict) -> dict:
    """A format-6 row as format 5 wrote it: its compact prompt's first line put back (the only thing
    format 6 changed in a row of place, stack or move)."""
    from alphaspace import tokens

    text = json.dumps(row, sort_keys=True, default=str).replace(
        json.dumps(tokens.COMPACT_SYSTEM)[1:-1], json.dumps(FORMAT_5_SYSTEM)[1:-1]
    )
    return json.loads(text)


def dataset_digests(samples: int, format_5: bool = False) -> dict[str, str]:
    from alphaspace.dataset import GenerateConfig, kind_schedule, make_sample

    digests = {}
    for seed in (0, 1, 2):
        for encoding in ("compact", "desk"):
            config = GenerateConfig(
                samples=samples, seed=seed, encoding=encoding, mix={"place": 1, "stack": 1, "move": 1}
            )
            text = hashlib.sha256()
            for index, kind in enumerate(kind_schedule(config)):
                row = make_sample(config, index, kind)
                row = as_format_5(row) if format_5 else row
                text.update(json.dumps(row, sort_keys=True, default=str).encode())
            digests[f"seed {seed} {encoding}"] = text.hexdigest()
    return digests


def suite_digests() -> dict[str, object]:
    from alphaspace.judging.kinematic import kinematic_execute
    from alphaspace.planner import plan

    suites = _suites_module()
    found: dict[str, object] = {}
    for name in suites.SUITES:
        path = suites.suite_path(name)
        with tempfile.TemporaryDirectory() as folder:
            rebuilt = suites.write_suite(name, Path(folder) / path.name).read_bytes()
        # A request that cannot be done has no plan to judge: its digest is the suite file's.
        verdicts = [
            int(kinematic_execute(e.scene, e.task, plan(e.scene, e.task)).success)
            for e in suites.load_suite(name).episodes
            if not hasattr(e.task, "reason")
        ]
        found[name] = {
            "file": hashlib.sha256(path.read_bytes()).hexdigest(),
            "rebuilt": hashlib.sha256(rebuilt).hexdigest(),
            "oracle kinematic successes": sum(verdicts),
            "verdicts": hashlib.sha256(bytes(verdicts)).hexdigest(),
        }
    return found


def main() -> None:
    try:
        from alphaspace.runtime import configure_process
    except ImportError:  # a commit from before the process defaults had their module
        pass
    else:
        configure_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--samples", type=int, default=3000, help="rows per seed and encoding")
    parser.add_argument(
        "--as-format-5", action="store_true", help="digest format-6 rows as format 5 wrote them (``as_format_5``)"
    )
    args = parser.parse_args()
    digest = {"dataset": dataset_digests(args.samples, args.as_format_5), "suites": suite_digests()}
    args.out.write_text(json.dumps(digest, indent=1, sort_keys=True) + "\n")
    print(json.dumps(digest, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
