"""Fixed evaluation suites: small, versioned JSONL files of (scene, task) episodes kept in the repo.

Every line is ``{"suite", "version", "episode", "seed", "scene", "task"}``. Suite seeds have the top
bit of a 64-bit integer set; dataset sample seeds are 63-bit (``dataset.sample_seed``), so no suite
episode ever shares a seed with a training sample.

* ``eb-subset-24``: 12 place and 12 stack episodes, the size and mix of the paper's evaluation
  (our own suite, not EB-Manipulation).
* ``standard-900``: 300 each of place, stack and move on the ``default`` profile.
* ``hard``: 8-10 objects drawn from few colours and shapes, tall objects, objects at the table's edge,
  containers as close to their neighbours as the gripper allows.
* ``unique``: the uniqueness variant (no two objects share a shape, containers aside).
* ``eb-spatial-24``: 12 pick and 12 stack episodes built like EB-Manipulation's spatial subset (two
  objects of one shape and two containers; two objects each of two shapes; random colours), in EB's
  own sentences: "Pick up the left object and place it into the rear container.", "Stack the front
  cube and the right star in sequence." The closest analogue here of the subset the paper evaluated.
* ``spatial-600``: 200 each of place, stack and move whose instructions name the source, the target
  or both by relative references (left / right / front / rear, -most, tallest / shortest, nearest),
  half in EB-like scenes, half in ordinary ones.
* ``paraphrase-900``: ``standard-900``'s scenes and tasks, its instructions drawn only from the
  held-out families (``tasks.language.HELD_OUT``) that no dataset contains.
* ``natural-900``: 300 each of place, stack and move in new scenes, worded as people write and only
  from held-out families: names without an article, an object named and then called "it", a
  direction after the noun ("the cube off to the left"), direction words no dataset holds ("the
  left-side cube", "the hindmost object"), a goal stated ("the red cube belongs in the box"), a
  fifth each.
* ``sort-300``: 300 shape-sorter episodes (``tasks.sort``), a third each: EB-like scenes (two
  objects of one shape and the sorter) in EB's own sentence ("Put the left star into the shape
  sorter."), EB-like scenes worded from held-out families, and ordinary scenes with distractors
  worded from held-out families; EB's direction rule in its scenes.
* ``wipe-300``: 300 wipe episodes (``tasks.wipe``), a third each as ``sort-300``'s: EB-like scenes
  (the sponge and two areas of one outline) in EB's own sentence ("Wipe the left area."), EB-like
  scenes worded from held-out families, and ordinary scenes with distractors worded from held-out
  families; EB's direction rule in its scenes.
* ``eb-spatial-48``: EB-Manipulation's four spatial families, 12 each, as EB builds and words them:
  pick and place, stack, shape sorter and wipe, every reference by EB's direction rule.
* ``refuse-300``: 50 requests of each refusal reason (``world.REFUSAL_REASONS``: an absent or
  ambiguous object, a container to move, an unsupported request, a point off the table, a point
  another object stands on) in ordinary scenes, worded from held-out families only
  (``tasks.refusals``). Its counts are by reason, not by kind; a policy should refuse every one.
* ``disturbed-300``: 100 each of place, stack and move, drawn as ``standard-900``'s are, with 30%
  grasp slips and 20% nudges (``judging.disturbances``), which each episode's seed draws. Its lines
  carry the rates in an optional ``disturbances`` field (``{"slip": 0.3, "nudge": 0.2}``) that other
  suites' lines lack; ``LoadedSuite.disturbances`` reads it back. Run it in the closed loop
  (``evaluation.closed_loop``): open loop, a disturbed episode mostly fails.

Version 2: the instructions come from the compositional generator, and "Stack the A and the B in
sequence" names the base first (version 1's standard suites hold the same scenes and tasks).
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from alphaspace.dataset import splitmix64
from alphaspace.errors import AlphaSpaceError, ConstraintError, SuiteError
from alphaspace.judging.disturbances import Disturbances
from alphaspace.tasks import (
    Episode,
    Task,
    free_cell,
    natural_phrase,
    phrase,
    sample_episode,
    sample_spatial_episode,
)
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.refusals import sample_impossible
from alphaspace.world import (
    COLORS,
    CONTAINER,
    GRASPABLE_SHAPES,
    MAX_HEIGHT,
    REFUSAL_REASONS,
    Scene,
    SceneObject,
    SceneProfile,
    get_profile,
)

VERSION = 2
SUITE_BIT = 1 << 63
SUITES: dict[str, dict[str, int]] = {
    "eb-subset-24": {"place": 12, "stack": 12},
    "standard-900": {"place": 300, "stack": 300, "move": 300},
    "hard": {"place": 50, "stack": 50, "move": 50},
    "unique": {"place": 50, "stack": 50, "move": 50},
    "eb-spatial-24": {"place": 12, "stack": 12},
    "spatial-600": {"place": 200, "stack": 200, "move": 200},
    "paraphrase-900": {"place": 300, "stack": 300, "move": 300},
    "natural-900": {"place": 300, "stack": 300, "move": 300},
    "refuse-300": {reason: 50 for reason in REFUSAL_REASONS},
    "sort-300": {"sort": 300},
    "wipe-300": {"wipe": 300},
    "eb-spatial-48": {"place": 12, "stack": 12, "sort": 12, "wipe": 12},
    "disturbed-300": {"place": 100, "stack": 100, "move": 100},
}
# The disturbances a suite's episodes carry (its lines' ``disturbances`` field); others have none.
SUITE_DISTURBANCES: dict[str, Disturbances] = {"disturbed-300": Disturbances(slip=0.3, nudge=0.2)}
REFUSAL_SUITES = frozenset({"refuse-300"})  # suites whose counts are by refusal reason
# The kinds whose sentences refuse-300's requests are worded in: the pick and place's, as when it
# was drawn (a kind registered later has its own refusals in its own suite).
REFUSAL_KINDS = ("place", "stack", "move")
# What each natural-900 episode's instruction does, in turn: (frames, name style) for
# ``tasks.natural_phrase``, all held out.
NATURAL_FORMS: tuple[tuple[str, str], ...] = (
    ("ordinary", "bare"),
    ("natural-it", "article"),
    ("ordinary", "post"),
    ("ordinary", "synonym"),
    ("natural-goal", "article"),
)
HARD_PROFILE = get_profile("hard")


def suite_seed(name: str, index: int) -> int:
    digest = int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "big") ^ len(name)
    return SUITE_BIT | (splitmix64(splitmix64(digest) ^ index) >> 1)


def _hard_scene(rng: random.Random, kind: str) -> tuple[Scene, Task]:
    """A crowded scene: few colours and shapes, tall objects, one object at the edge, a container hemmed in."""
    profile = HARD_PROFILE
    for _ in range(200):
        colors = rng.sample(list(COLORS), 3)
        shapes = rng.sample(list(GRASPABLE_SHAPES), 2)
        count = rng.randint(profile.min_objects, profile.max_objects)
        pairs = [(c, s) for c in colors for s in [*shapes, CONTAINER]]
        rng.shuffle(pairs)
        source_pair = next(p for p in pairs if p[1] != CONTAINER)
        if kind == "place":
            target_pair = next(p for p in pairs if p[1] == CONTAINER)
        elif kind == "stack":
            target_pair = next(p for p in pairs if p[1] != CONTAINER and p != source_pair)
        else:
            target_pair = None
        chosen = [source_pair] + ([target_pair] if target_pair else [])
        chosen += [p for p in pairs if p not in chosen][: count - len(chosen)]
        if len(chosen) < count or sum(s == CONTAINER for _, s in chosen) > 3:
            continue
        heights = []
        for index, (_, shape) in enumerate(chosen):
            low, high = profile.height_range(shape)
            tall = index >= len(chosen) - 3 and shape != CONTAINER
            heights.append(rng.randint(max(low, MAX_HEIGHT - 5), high) if tall else rng.randint(low, high))
        placed = _place_tightly(rng, [(c, s, h) for (c, s), h in zip(chosen, heights, strict=True)], profile)
        if placed is None:
            continue
        scene = Scene(tuple(placed), profile.name)
        if kind == "move":
            cell = free_cell(rng, scene, 0, profile, tries=2000)
            if cell is None:
                continue
            task = Task("move", 0, target_cell=cell)
        else:
            task = Task(kind, 0, 1)
        order = list(range(len(placed)))
        rng.shuffle(order)
        shuffled = Scene(tuple(placed[i] for i in order), profile.name)
        task = Task(task.kind, order.index(0), order.index(1) if kind != "move" else None, task.target_cell)
        return shuffled, task.with_instruction(phrase(shuffled, task, rng))
    raise ConstraintError("could not build a hard scene in 200 attempts")


def _place_tightly(
    rng: random.Random, identities: list[tuple[str, str, int]], profile: SceneProfile
) -> list[SceneObject] | None:
    """One object on the table's edge, each container's nearest neighbour at the least allowed distance."""
    placed: list[SceneObject] = []

    def fits(x: int, y: int, shape: str, height: int) -> bool:
        low, high = profile.position_range(shape)
        return (
            low <= x <= high
            and low <= y <= high
            and not any(profile.conflict((shape, height, x, y), (o.shape, o.height, o.x, o.y)) for o in placed)
        )

    order = sorted(range(len(identities)), key=lambda i: identities[i][1] != CONTAINER)
    positions: dict[int, SceneObject] = {}
    for rank, index in enumerate(order):
        color, shape, height = identities[index]
        low, high = profile.position_range(shape)
        for _ in range(400):
            anchor = next((o for o in placed if o.shape == CONTAINER), None) if rank % 2 else None
            if rank == len(order) - 1:
                x, y = rng.choice([low, high]), rng.randint(low, high)
                if rng.random() < 0.5:
                    x, y = y, x
            elif anchor is not None:
                angle = rng.uniform(0, 2 * math.pi)
                reach = math.ceil(profile.required_distance(shape, anchor.shape))
                x, y = round(anchor.x + reach * math.cos(angle)), round(anchor.y + reach * math.sin(angle))
            else:
                x, y = rng.randint(low, high), rng.randint(low, high)
            if fits(x, y, shape, height):
                obj = SceneObject(color, shape, x, y, height)
                placed.append(obj)
                positions[index] = obj
                break
        else:
            return None
    return [positions[i] for i in range(len(identities))]


def _relative_episode(rng: random.Random, kind: str, spatial: bool) -> tuple[Scene, Task]:
    """An episode whose instruction names at least one object by a relative reference."""
    profile = get_profile("default")
    if spatial:
        return sample_spatial_episode(rng, kind, profile)
    while True:
        scene, task = sample_episode(rng, kind, profile, references=1.0)
        if task.source_ref is not None or task.target_ref is not None:
            return scene, task


def _natural_episode(rng: random.Random, kind: str, index: int) -> tuple[Scene, Task]:
    """A new episode worded as people write, from held-out families only: names without an article,
    an object named and then called "it", a direction after the noun, a direction word we never
    train on, a goal stated; in turn. A direction needs two of a kind, so those scenes are built
    like EB-Manipulation's."""
    frames, style = NATURAL_FORMS[index % len(NATURAL_FORMS)]
    profile = get_profile("default")
    if style in ("post", "synonym"):
        scene, task = sample_spatial_episode(rng, kind, profile)
    else:
        scene, task = sample_episode(rng, kind, profile, references=0.5)
    get = get_kind(kind)
    wanted = {"natural-it": "it", "natural-goal": "goal"}.get(frames)
    for _ in range(100):  # a natural frame of the wanted form: a goal, or "it"
        phrasing = natural_phrase(scene, task, rng, held_out=True, frames=frames.split("-")[0], style=style)
        frame = phrasing.family.split("/")[1]
        if wanted is None or (frame.startswith("goal-") == (wanted == "goal") and frame in get.natural_frames):
            return scene, task.with_instruction(phrasing)
    raise ConstraintError(f"no natural {kind} wording of form {frames} in 100 draws")


def _fixture_episode(rng: random.Random, kind: str, index: int) -> tuple[Scene, Task]:
    """``sort-300``'s and ``wipe-300``'s episode ``index``: EB's scene and sentence, EB's scene in
    held-out words, or an ordinary scene in held-out words, in turn."""
    profile = get_profile("default")
    form = index % 3
    if form == 2:
        return sample_episode(rng, kind, profile, held_out=True, references=0.5 if kind == "wipe" else 0.0)
    scene, task = sample_spatial_episode(rng, kind, profile, eb_wording=True)
    if form == 1:
        task = task.with_instruction(phrase(scene, task, rng, held_out=True))
    return scene, task


def build_suite(name: str) -> list[Episode]:
    """The suite's episodes, rebuilt from their seeds (what the committed file holds)."""
    if name not in SUITES:
        raise SuiteError(f"unknown suite {name!r}; known: {', '.join(SUITES)}")
    episodes = []
    index = 0
    for kind, count in SUITES[name].items():
        for _ in range(count):
            seed = suite_seed(name, index)
            rng = random.Random(seed)
            if name == "hard":
                scene, task = _hard_scene(rng, kind)
            elif name in ("eb-spatial-24", "eb-spatial-48"):
                scene, task = sample_spatial_episode(rng, kind, get_profile("default"), eb_wording=True)
            elif name == "spatial-600":
                scene, task = _relative_episode(rng, kind, spatial=index % 2 == 0)
            elif name == "natural-900":
                scene, task = _natural_episode(rng, kind, index)
            elif name in ("sort-300", "wipe-300"):
                scene, task = _fixture_episode(rng, kind, index)
            elif name in REFUSAL_SUITES:
                scene, task = sample_impossible(rng, get_profile("default"), kind, held_out=True, kinds=REFUSAL_KINDS)
            elif name == "paraphrase-900":
                # standard-900's episode of the same index, worded from a held-out family
                seed = suite_seed("standard-900", index)
                scene, task = sample_episode(random.Random(seed), kind, get_profile("default"))
                task = task.with_instruction(phrase(scene, task, rng, held_out=True))
            else:
                scene, task = sample_episode(rng, kind, get_profile("default"), unique=name == "unique")
            episodes.append(Episode(scene, task, name, index, seed))
            index += 1
    return episodes


def suite_path(name: str) -> Path:
    return Path(str(resources.files("alphaspace.evaluation") / "data" / f"{name}.v{VERSION}.jsonl"))


def write_suite(name: str, path: Path | None = None) -> Path:
    path = path or suite_path(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".partial")
    disturbances = SUITE_DISTURBANCES.get(name)
    lines = []
    for episode in build_suite(name):
        line = episode.to_dict(VERSION)
        if disturbances is not None:
            line["disturbances"] = disturbances.to_dict()
        lines.append(json.dumps(line, separators=(",", ":")) + "\n")
    temporary.write_text("".join(lines))
    temporary.replace(path)
    return path


@dataclass
class LoadedSuite:
    name: str
    episodes: list[Episode]
    errors: list[str]  # one message per malformed line; those episodes are lost, the rest run
    # Each episode's disturbances, in order, where its line has some (None: undisturbed); empty
    # when no line has any.
    disturbances: list[Disturbances | None] = field(default_factory=list)

    def disturbance(self, index: int) -> Disturbances | None:
        """Episode ``index``'s disturbances (None: undisturbed)."""
        return self.disturbances[index] if self.disturbances else None


def load_suite(name_or_path: str | Path, limit: int = 0) -> LoadedSuite:
    """A suite by name (the packaged file) or from a JSONL path; malformed lines are reported, not fatal.
    With ``limit``, only that many of its episodes, spread evenly over it: a suite lists its episodes
    kind by kind, so each kind keeps its share."""
    text_name = str(name_or_path)
    path = suite_path(text_name) if text_name in SUITES else Path(name_or_path)
    if not path.is_file():
        raise SuiteError(f"no suite {text_name!r}: known suites are {', '.join(SUITES)}, or give a JSONL path")
    episodes, errors = [], []
    disturbances: list[Disturbances | None] = []
    with path.open() as handle:
        for number, line in enumerate(handle, 1):
            if not line.strip():
                continue
            try:
                data = json.loads(line)
                episode = Episode.from_dict(data)
                disturbed = Disturbances.from_dict(data["disturbances"]) if data.get("disturbances") else None
            except (json.JSONDecodeError, KeyError, TypeError, ValueError, AlphaSpaceError) as error:
                errors.append(f"{path.name} line {number}: {type(error).__name__}: {error}")
                continue
            episodes.append(episode)
            disturbances.append(disturbed)
    name = episodes[0].suite if episodes else path.stem
    if 0 < limit < len(episodes):
        keep = [k * len(episodes) // limit for k in range(limit)]
        episodes, disturbances = [episodes[k] for k in keep], [disturbances[k] for k in keep]
    if not any(disturbances):
        disturbances = []
    return LoadedSuite(name, episodes, errors, disturbances)
