"""Instructions with real verbs our generator never writes, on a suite's scenes and tasks.

    .venv/bin/python bench/unseen_verbs.py --checkpoint demo-output/model --suite standard-900

Every place and stack episode of the suite is worded again, once for each frame below, with a verb
drawn (seeded) from ``VERBS``: English verbs that appear in no frame, request form or name of
``alphaspace.tasks.language`` (checked at start), so neither a training split nor ``paraphrase-900``
holds them. The objects keep the suite's names (its relative references too). Each wording is judged
with grounded decoding by the kinematic checker; the table gives the successes per frame, by kind.
A model that reads the roles from the prepositions and word order passes whatever the verb.
"""

from __future__ import annotations

import argparse
import collections
import random

from alphaspace.runtime import configure_process

VERBS = ("hoist", "lay", "perch", "transfer", "position", "park", "tuck", "plop", "lower", "nudge", "carry", "haul")
FRAMES = {
    "place": {
        "verb-into": "{Verb} {source} into {target}.",
        "verb-in": "Please {verb} {source} in {target}.",
        "verb-and-it": "{Verb} {source} and {verb2} it into {target}.",
    },
    "stack": {
        "verb-onto": "{Verb} {source} onto {target}.",
        "verb-on-top": "Could you {verb} {source} on top of {target}?",
        "verb-and-it": "{Verb} {source} and {verb2} it on {target}.",
    },
}


def main() -> None:
    from alphaspace.evaluation.runner import evaluate
    from alphaspace.evaluation.suites import LoadedSuite, load_suite
    from alphaspace.policies import ModelPolicy
    from alphaspace.tasks import Episode
    from alphaspace.tasks.language import Phrasing, known_words, reference_words

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--suite", default="standard-900")
    parser.add_argument("--limit", type=int, default=0, help="only the first N place and N stack episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    configure_process()
    assert not set(VERBS) & known_words(), set(VERBS) & known_words()

    rng = random.Random(args.seed)
    episodes, labels = [], []
    for kind, frames in FRAMES.items():
        chosen = [e for e in load_suite(args.suite).episodes if e.task.kind == kind]
        for episode in chosen[: args.limit or None]:
            task, scene = episode.task, episode.scene
            source = reference_words(scene, task.source, task.source_ref, rng)
            target = reference_words(scene, task.target, task.target_ref, rng)
            for name, template in frames.items():
                verb, verb2 = rng.sample(VERBS, 2)
                text = template.format(Verb=verb.capitalize(), verb=verb, verb2=verb2, source=source, target=target)
                reworded = task.with_instruction(Phrasing(text, f"{kind}/{name}/unseen"))
                episodes.append(Episode(scene, reworded, episode.suite, episode.episode, episode.seed))
                labels.append((kind, name))
    policy = ModelPolicy(args.checkpoint, grounded=True)
    result = evaluate(
        LoadedSuite(f"{args.suite}-unseen-verbs", episodes, []), policy, "kinematic", workers=args.workers
    )
    counts: collections.Counter[tuple[str, str, bool]] = collections.Counter()
    for label, episode in zip(labels, result.episodes, strict=True):  # in the episodes' order
        counts[(*label, bool(episode["success"]))] += 1
    print(f"{args.suite}, place and stack worded with unseen verbs, {args.checkpoint} (grounded, kinematic)")
    print("| kind | frame | success |\n|---|---|---|")
    for kind, frames in FRAMES.items():
        for name in frames:
            right, total = counts[(kind, name, True)], counts[(kind, name, True)] + counts[(kind, name, False)]
            print(f"| {kind} | {name} | {right}/{total} |")
    right = sum(v for k, v in counts.items() if k[2])
    print(f"\n{right}/{len(episodes)} in all")


if __name__ == "__main__":
    main()
