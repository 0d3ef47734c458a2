"""Whether a model reads a stack stated as a goal: natural-900's goal stacks worded again, the same
scenes and tasks, in training frames, held-out ones, lower case and made-up verbs (docs/benchmarks.md,
"Natural wordings"). Grounded decoding, kinematic judge.

    python bench/capital_probe.py --checkpoint runs/natural/seed-0/model
"""

from __future__ import annotations

import argparse
import random

from alphaspace.runtime import configure_process

# (label, frame over {source} and {target}, lower case?)
WORDINGS = (
    ("The X should be on top of the Y (training frame)", "{source} should be on top of {target}", False),
    ("The X goes on the Y (training frame)", "{source} goes on {target}", False),
    ("The X belongs on top of the Y (held out)", "{source} belongs on top of {target}", False),
    ("the X belongs on top of the Y (lower case)", "{source} belongs on top of {target}", True),
    ("The X blick zoon on top of the Y (made-up verbs)", "{source} blick zoon on top of {target}", False),
    ("Please make sure the X sits on top of the Y", "please make sure {source} sits on top of {target}", False),
)


def main() -> None:
    configure_process()
    from alphaspace.evaluation.runner import evaluate
    from alphaspace.evaluation.suites import NATURAL_FORMS, LoadedSuite, load_suite
    from alphaspace.policies import ModelPolicy
    from alphaspace.tasks import Episode
    from alphaspace.tasks.language import Phrasing, reference_words

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    goals = [
        e
        for e in load_suite("natural-900").episodes
        if e.task.kind == "stack" and NATURAL_FORMS[e.episode % len(NATURAL_FORMS)][0] == "natural-goal"
    ]
    policy = ModelPolicy(args.checkpoint)
    rng = random.Random(0)
    print("| wording | right |\n|---|---|")
    for label, frame, lower in WORDINGS:
        worded = []
        for e in goals:
            source = reference_words(e.scene, e.task.source, e.task.source_ref, rng)
            target = reference_words(e.scene, e.task.target, e.task.target_ref, rng)
            text = frame.format(source=source, target=target)
            text = text.lower() if lower else text[0].upper() + text[1:]
            task = e.task.with_instruction(Phrasing(text, "stack/probe/plain"))
            worded.append(Episode(e.scene, task, "probe", e.episode, e.seed))
        result = evaluate(LoadedSuite("probe", worded, []), policy, "kinematic", workers=args.workers, progress=False)
        print(f"| {label} | {result.successes}/{len(worded)} |", flush=True)


if __name__ == "__main__":
    main()
