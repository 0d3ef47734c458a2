"""How often EB-Manipulation's anonymous objects can be given their roles, and how often rightly.

    .venv/bin/python bench/eb_anonymous_roles.py --episodes 300

EB writes its objects as ``'object N'`` (sorted by Y), so its text alone does not say which are
containers or which pair is which shape. ``serve.eb.infer_roles`` tries every split of the four
objects of an EB spatial pick or stack scene into EB's roles where both direction words hold by EB's
dominant-axis rule, and decides only when every such split names the same source and target; in a
shape-sorter scene the sorter is the entry at z 37 and the word decides between the two others, in a
wipe scene the sponge is the entry at z 19 and the word decides between the two areas (z 15). This
draws EB-like scenes (``sample_spatial_episode`` with EB's sentences), keeps those whose words hold
by EB's rule (EB resamples until they do), writes them as EB does, and counts the decided and the
right.
"""

from __future__ import annotations

import argparse
import random

from alphaspace.runtime import configure_process


def main() -> None:
    configure_process()
    from alphaspace.serve import eb
    from alphaspace.tasks import sample_spatial_episode
    from alphaspace.world import get_profile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300, help="scenes of each family")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    for kind, family in (("place", "pick"), ("stack", "stack"), ("sort", "shape sorter"), ("wipe", "wipe")):
        drawn = decided = right = 0
        while drawn < args.episodes:
            scene, task = sample_spatial_episode(rng, kind, get_profile("default"), eb_wording=True)
            order = sorted(range(len(scene.objects)), key=lambda k: scene.objects[k].y)
            z = {"sort": {task.target: eb.SORTER_Z + 4.0}, "wipe": {task.source: 19.0}}.get(kind, {})
            standing = 15.0 if kind == "wipe" else 17.0  # EB's areas lie at the table's bin
            entries = [
                (f"object {n + 1}", scene.objects[k].x, scene.objects[k].y, z.get(k, standing))
                for n, k in enumerate(order)
            ]
            roles = [(task.source_ref, task.source, None), (task.target_ref, task.target, task.source)]
            holds = all(
                eb._named(ref.relation, tuple(order.index(k) for k in ref.candidates(scene, exclude)), entries)
                == order.index(index)
                for ref, index, exclude in roles
                if ref is not None  # the sorter: named by its shape; the sponge: never named
            )
            if not holds:
                continue  # EB would have drawn this scene again
            drawn += 1
            names, note = eb.infer_roles(task.instruction, entries)
            if names:
                decided += 1
                source, target = (entries[order.index(k)][0] for k in (task.source, task.target))
                if kind == "sort":
                    right += f"{target} is the sorter" in note and f"{source} the " in note
                elif kind == "wipe":
                    right += f"{source} is the sponge" in note and f"{target} the " in note
                else:
                    said = note.split("), ")[1]
                    right += said.startswith(f"{source} is the") and f" and {target} the" in said
        print(f"{family}: {drawn} EB-rule scenes, {decided} decided, {right} of them right")


if __name__ == "__main__":
    main()
