"""Requests in sentence forms no generator family writes, possible and impossible, on a suite's scenes.

    .venv/bin/python bench/unseen_wordings.py --checkpoint demo-output/model --suite standard-900 --limit 60

Each place, stack and move episode of the suite (the first ``--limit`` of each kind) is worded again
once in each form below: prepositions our frames never use ("inside of", "within", "upon", "atop"),
questions and wishes instead of commands, relations no kind places by that ``tasks.language`` never
writes ("alongside", "underneath", "opposite", "away from", "between"), two requests joined by words
none of its sequences use, and one object with nothing asked of it. The objects keep the suite's
names; the other object an impossible form names is one that could be moved, and its point one no
object stands on, so that each form fails only for what it says. A possible form must be planned
and succeed (kinematic judge); an impossible one must be refused as ``unsupported``. Checked at
start: none of these forms' words is a frame, request or join word of ``tasks.language``, so no
training split or suite holds them.
"""

from __future__ import annotations

import argparse
import collections
import random

from alphaspace.runtime import configure_process

# (form name, template): {source}, {target}, {other} (another object), {point}; {Source} capitalised.
POSSIBLE = {
    "place": {
        "inside-of": "Would it be possible to lift {source} and lower it inside of {target}?",
        "within": "I'd love {source} to finish within {target}.",
    },
    "stack": {
        "upon": "Could {source} rest upon {target}?",
        "atop": "Lay {source} atop {target}, thanks.",
    },
    "move": {
        "carry-over": "Carry {source} over to {point} for me.",
    },
}
UNSUPPORTED = {
    "alongside": "Lay {source} alongside {target}.",
    "underneath": "Could you tuck {source} underneath {target}?",
    "opposite": "Park {source} opposite {target}.",
    "away-from": "Keep {source} away from {target}, please.",
    "between": "Set {source} between {target} and {other}.",
    "once-done": "Lower {source} into {target}. Once done, lay {other} atop {source}.",
    "also": "Drop {source} in {target} and also carry {other} over to {point}.",
    "lift-only": "Lift {source} a little.",
    "photograph": "Photograph {source} from overhead.",
}
# Words of these forms that our generator must never write (checked against ``known_words``).
NEW_WORDS = {"possible", "lower", "finish", "love", "rest", "lay", "thanks", "carry", "alongside", "tuck"}
NEW_WORDS |= {"underneath", "opposite", "park", "keep", "away", "between", "once", "done", "also", "lift"}
NEW_WORDS |= {"little", "photograph", "overhead", "within", "upon"}


def main() -> None:
    from alphaspace.evaluation.runner import evaluate
    from alphaspace.evaluation.suites import LoadedSuite, load_suite
    from alphaspace.policies import ModelPolicy, OraclePolicy
    from alphaspace.tasks import Episode, Impossible
    from alphaspace.tasks.language import Phrasing, format_point, known_words, name_phrases, reference_words
    from alphaspace.tasks.refusals import point_taken

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", help="model checkpoint (default: the oracle)")
    parser.add_argument("--suite", default="standard-900")
    parser.add_argument("--limit", type=int, default=60, help="episodes of each kind to word again")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--misses", action="store_true", help="print each episode not answered as expected")
    args = parser.parse_args()
    configure_process()
    assert not NEW_WORDS & known_words(), NEW_WORDS & known_words()

    rng = random.Random(args.seed)
    episodes, labels = [], []
    for kind in ("place", "stack", "move"):
        chosen = [e for e in load_suite(args.suite).episodes if e.task.kind == kind][: args.limit]
        for episode in chosen:
            task, scene = episode.task, episode.scene
            source = reference_words(scene, task.source, task.source_ref, rng)
            target = reference_words(scene, task.target, task.target_ref, rng) if task.target is not None else ""
            # Another object to name, one that could be moved, and for a move a point where none stands:
            # so that each impossible form fails only for what it says.
            others = [
                k for k, o in enumerate(scene.objects) if k not in (task.source, task.target) and not o.is_container
            ]
            other = reference_words(scene, rng.choice(others), None, rng) if others else ""
            cell = task.target_cell
            while cell is None or point_taken(scene, cell, None) is not None:
                cell = (rng.randrange(5, 95), rng.randrange(5, 95))
            point = format_point(*cell, "brackets")
            values = {"source": source, "target": target, "other": other, "point": point}
            for name, template in POSSIBLE[kind].items():
                text = template.format(**values)
                reworded = task.with_instruction(Phrasing(text, f"{kind}/{name}/unseen"))
                episodes.append(Episode(scene, reworded, episode.suite, episode.episode, episode.seed))
                labels.append(("possible", name))
            if task.target is None or not other:
                continue  # the impossible forms name a target and another object
            for name, template in UNSUPPORTED.items():
                text = template.format(**values)
                text = text[0].upper() + text[1:]
                phrase = next((p for p in name_phrases(text) if p.lower() == source.lower()), "")
                request = Impossible("", "unsupported", text, "request", "", task.source, phrase, None)
                if not phrase:
                    request = Impossible("", "unsupported", text)
                episodes.append(Episode(scene, request, episode.suite, episode.episode, episode.seed))
                labels.append(("unsupported", name))
    policy = ModelPolicy(args.checkpoint, grounded=True) if args.checkpoint else OraclePolicy()
    result = evaluate(LoadedSuite(f"{args.suite}-unseen-wordings", episodes, []), policy, "kinematic", args.workers)
    counts: collections.Counter[tuple[str, str, bool]] = collections.Counter()
    for label, episode in zip(labels, result.episodes, strict=True):
        right = bool(episode["success"]) and (label[0] == "possible" or episode.get("refusal") == "unsupported")
        counts[(*label, right)] += 1
        if args.misses and not right:
            print(f"{label[1]}: {episode['instruction']} -> {episode.get('refusal') or episode['outcome']}")
    print(f"{args.suite}, worded in unseen forms, {args.checkpoint or 'oracle'} (grounded, kinematic)")
    print("| expected | form | right |\n|---|---|---|")
    for expected, forms in (("possible", {n for k in POSSIBLE.values() for n in k}), ("unsupported", UNSUPPORTED)):
        for name in sorted(forms):
            right, wrong = counts[(expected, name, True)], counts[(expected, name, False)]
            print(f"| {expected} | {name} | {right}/{right + wrong} |")
    right = sum(v for k, v in counts.items() if k[2])
    print(f"\n{right}/{len(episodes)} in all")


if __name__ == "__main__":
    main()
