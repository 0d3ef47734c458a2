"""Which phrase a model's reasoning takes for a stack's source, against the oracle's, frame by frame.

    .venv/bin/python bench/role_choice.py --checkpoint runs/demo-seeds-v9/seed-1/model --suite spatial-600

Decodes every stack episode of the suite with grounded decoding and compares the phrase the
reasoning copies after ``Source, `` with the oracle's. Prints, per instruction frame (the family's
second part: ``stack-onto``, ``in-sequence``, ...), how many chose the oracle's phrase, split by how
the two roles are named (both directly, both relatively, or one of each), and lists the misses.
"""

from __future__ import annotations

import argparse
import collections
import re

from alphaspace.runtime import configure_process

SOURCE_PHRASE = re.compile(r"^Source, (.+?)(?=, by |:)", re.MULTILINE)


def source_phrase(reasoning: str) -> str:
    """The phrase the reasoning copies for the source ("" when it names none)."""
    match = SOURCE_PHRASE.search(reasoning)
    return match.group(1) if match else ""


def main() -> None:
    from alphaspace import planner
    from alphaspace.evaluation.suites import load_suite
    from alphaspace.policies import ModelPolicy

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--suite", default="spatial-600")
    parser.add_argument("--misses", type=int, default=10, help="misses to list")
    args = parser.parse_args()
    configure_process()

    episodes = [e for e in load_suite(args.suite).episodes if e.task.kind == "stack"]
    answers = ModelPolicy(args.checkpoint, grounded=True).answer_batch([(e.scene, e.task) for e in episodes])
    counts: collections.Counter[tuple[str, str, bool]] = collections.Counter()
    misses = []
    for episode, answer in zip(episodes, answers, strict=True):
        task = episode.task
        wanted = source_phrase(planner.plan(episode.scene, task).reasoning)
        chosen = source_phrase(answer)
        frame = task.family.split("/")[1] if "/" in task.family else task.family
        naming = {0: "both direct", 1: "one relative", 2: "both relative"}[
            (task.source_ref is not None) + (task.target_ref is not None)
        ]
        right = chosen.lower() == wanted.lower()
        counts[(frame, naming, right)] += 1
        if not right:
            misses.append(f"{task.instruction!r}: took {chosen!r}, the source is {wanted!r}")

    print(f"{args.suite}, {len(episodes)} stacks, {args.checkpoint}: the source's phrase as the oracle's")
    print("| frame | both direct | one relative | both relative |\n|---|---|---|---|")
    for frame in sorted({key[0] for key in counts}):
        cells = []
        for naming in ("both direct", "one relative", "both relative"):
            total = counts[(frame, naming, True)] + counts[(frame, naming, False)]
            cells.append(f"{counts[(frame, naming, True)]}/{total}" if total else "-")
        print(f"| {frame} | " + " | ".join(cells) + " |")
    right = sum(v for k, v in counts.items() if k[2])
    print(f"\n{right}/{len(episodes)} chose the source's phrase; misses:")
    for line in misses[: args.misses]:
        print("  " + line)


if __name__ == "__main__":
    main()
