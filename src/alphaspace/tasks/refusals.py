"""Requests that cannot be done, from the same compositional generator as the possible ones.

``sample_impossible(rng, profile, reason)`` draws an ordinary scene and words a request about it
that cannot be done for ``reason`` (``world.REFUSAL_REASONS``):

* ``absent``: the source or the target named by a colour, a shape or both that no object has;
* ``ambiguous``: named by a shape or colour that two or more objects share, with nothing else said;
* ``not-graspable``: the thing to move is a container;
* ``unsupported``: one object and nothing to do with it ("wave at the red cube"), a relation no
  kind places by ("next to", "under"), nothing at all ("do nothing"), or two requests in one
  ("A, then B");
* ``off-table``: a move to a point off the grid;
* ``unreachable``: a move to a point another object stands on.

The sentences are the kinds' own frames, request forms and coordinate formats, so that a model
learns the boundary from what the request says of the scene, not from a wording of its own;
``held_out`` draws the held-out frames and forms only (the ``refuse-300`` suite), never a dataset's.
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Sequence

from alphaspace.errors import ConstraintError
from alphaspace.tasks import Impossible, Task, free_cell, language, sample_episode
from alphaspace.tasks.kinds import get_kind, task_kinds
from alphaspace.world import COLORS, CONTAINER, GRASPABLE_SHAPES, REFUSAL_REASONS, Refusal, Scene, SceneProfile

# A move's point this close to another object's centre is where that object stands (the scenes keep
# centres at least 4 apart, so no possible move's point is this close).
TAKEN_DISTANCE = 4.0
# Words for a container: (in training data, held out).
CONTAINER_WORDS = (("container", "box", "bowl"), ("bin", "basket"))
# The reasons that need a kind whose target is a point (a move's), to name the point.
_POINT_REASONS = frozenset({"off-table", "unreachable"})


def standing_at(positions: Sequence[Sequence[int]], point: Sequence[int], source: int | None) -> int | None:
    """Which of ``positions`` (x, y, ... each), ``source`` aside, stands at ``point``, or None: the
    rule the generator and the grounded grammar share."""
    for k, position in enumerate(positions):
        if k != source and math.dist(position[:2], point[:2]) < TAKEN_DISTANCE:
            return k
    return None


def point_taken(scene: Scene, point: tuple[int, int], source: int | None) -> int | None:
    """The object (not ``source``) that stands at ``point``, or None."""
    return standing_at([(o.x, o.y) for o in scene.objects], point, source)


def _container_word(rng: random.Random, held_out: bool) -> str:
    return rng.choice(CONTAINER_WORDS[held_out])


def _phrase_in(instruction: str, words: str) -> str | None:
    """The noun phrase of ``instruction`` that reads as ``words`` (``language.canonical_name``)."""
    wanted = language.canonical_name(words)
    return next((p for p in language.name_phrases(instruction) if language.canonical_name(p) == wanted), None)


def _absent_name(rng: random.Random, scene: Scene, container: bool, held_out: bool) -> str:
    """A name that fits no object of ``scene``: a colour and shape no object has together, a shape
    or a colour no object has."""
    shapes = [CONTAINER] if container else list(GRASPABLE_SHAPES)
    present = {(o.color, o.shape) for o in scene.objects}
    styles = ["pair"]
    if any(all(o.shape != s for o in scene.objects) for s in shapes):
        styles.append("shape")
    if any(all(o.color != c for o in scene.objects) for c in COLORS):
        styles.append("color")
    style = rng.choice(styles)

    def noun(shape: str) -> str:
        return _container_word(rng, held_out) if shape == CONTAINER else shape

    if style == "shape":
        return f"the {noun(rng.choice([s for s in shapes if all(o.shape != s for o in scene.objects)]))}"
    if style == "color":
        color = rng.choice([c for c in COLORS if all(o.color != c for o in scene.objects)])
        return f"the {color} {noun(rng.choice(shapes)) if container else rng.choice(['one', 'object'])}"
    pairs = [(c, s) for c in COLORS for s in shapes if (c, s) not in present]
    color, shape = rng.choice(pairs)
    return f"the {color} {noun(shape)}"


def _name(rng: random.Random, scene: Scene, index: int, held_out: bool) -> str:
    words = language.name_words(scene, index, rng)
    if scene.objects[index].is_container:
        words = words.replace(CONTAINER, _container_word(rng, held_out))
    return words


def _shared_name(rng: random.Random, scene: Scene, pool: list[int]) -> str | None:
    """A name that two or more of ``pool`` share (their shape alone, or their colour alone where no
    object outside the pool has it); None when no two share one."""
    options = []
    for shape in {scene.objects[k].shape for k in pool}:
        if sum(scene.objects[k].shape == shape for k in pool) >= 2:
            options.append(f"the {shape}")
    for color in {scene.objects[k].color for k in pool}:
        outside = any(o.color == color for k, o in enumerate(scene.objects) if k not in pool)
        if sum(scene.objects[k].color == color for k in pool) >= 2 and not outside:
            options.append(f"the {color} one")
    return rng.choice(sorted(options)) if options else None


def _build(rng: random.Random, scene: Scene, task: Task, reason: str, held_out: bool) -> Impossible | None:
    """The impossible request for ``reason`` in ``task``'s scene (its source and target as the
    objects the sentence names where they are fine), or None where this scene offers none."""
    kind = task.kind
    point = task.target_cell
    graspable = [k for k, o in enumerate(scene.objects) if not o.is_container]
    tool = get_kind(kind).tool is not None  # its sentences name no source (a wipe's sponge): only the target fails
    role = "target" if tool else "source" if task.target is None or rng.random() < 0.5 else "target"
    into_container = get_kind(kind).target == "container"
    source_words = _name(rng, scene, task.source, held_out)
    target_words = _name(rng, scene, task.target, held_out) if task.target is not None else None
    if reason == "absent":
        bad = _absent_name(rng, scene, into_container and role == "target", held_out)
    elif reason == "ambiguous":
        if role == "source":
            shared = _shared_name(rng, scene, graspable)
        else:
            fits = (lambda o: o.is_container) if into_container else (lambda o: not o.is_container)
            shared = _shared_name(rng, scene, [k for k, o in enumerate(scene.objects) if fits(o) and k != task.source])
        if shared is None:
            return None
        bad = shared
    elif reason == "not-graspable":
        containers = [k for k, o in enumerate(scene.objects) if o.is_container]
        if not containers:
            return None
        role, container = "source", rng.choice(containers)
        bad = _name(rng, scene, container, held_out)
        if into_container:
            others = [k for k in containers if k != container]
            if not others:
                return None
            target_words = _name(rng, scene, rng.choice(others), held_out)
    elif reason == "off-table":
        role = "target"
        big = rng.randint(100, 400)
        small = rng.randint(0, 99)
        point = rng.choice([(big, small), (small, big), (big, rng.randint(100, 400))])
        bad = ""
    else:  # unreachable
        role = "target"
        other = rng.choice([k for k in range(len(scene.objects)) if k != task.source])
        obj = scene.objects[other]
        point = (min(99, max(0, obj.x + rng.randint(-1, 1))), min(99, max(0, obj.y + rng.randint(-1, 1))))
        bad = ""
    if role == "source":
        source_words = bad
    elif target_words is not None and bad:
        target_words = bad
    further = {role: _name(rng, scene, index, held_out) for role, index in task.roles}
    phrasing = language.compose(
        kind, source_words, target_words, point, rng, held_out, further=further, points=task.points
    )
    text = phrasing.text
    source = task.source if role == "target" else None
    source_phrase = _phrase_in(text, source_words) if source is not None and not tool else ""
    phrase = _phrase_in(text, bad) if bad else ""
    if phrase is None or source_phrase is None:
        return None  # the reader would not find the phrase as written: draw another
    if reason == "unreachable" and (point is None or point_taken(scene, point, task.source) is None):
        return None
    return Impossible(kind, reason, text, role, phrase, source, source_phrase, point, f"{phrasing.family}/{reason}")


def _unsupported(
    rng: random.Random, scene: Scene, task: Task, profile: SceneProfile, held_out: bool
) -> Impossible | None:
    """A request no kind does: an unsupported frame, or two requests joined. Where it names an
    object to act on (the first request's source), that is its source: the refusal comes after the
    source's line, where the rest of the request tells whether a kind does it."""
    request = rng.choice(language._parts(language.REQUESTS, None if held_out else False))
    source_words = None
    if rng.random() < 0.35:
        join = rng.choice(language._parts(language.SEQUENCE_JOINS, held_out))
        first, source_words = _plain_body(rng, scene, task, held_out)
        others = [k for k, o in enumerate(scene.objects) if not o.is_container and k != task.source]
        second_task = task
        if others:
            mover = rng.choice(others)
            cell = free_cell(rng, scene, mover, profile)
            if cell is not None:
                second_task = Task("move", mover, target_cell=cell)
        second = _plain_body(rng, scene, second_task, held_out)[0]
        body, family = language.SEQUENCE_JOINS[join].format(first=first, second=second), f"sequence/{join}"
    else:
        frame = rng.choice(language._parts(language.UNSUPPORTED_FRAMES, held_out))
        target = rng.choice([k for k in range(len(scene.objects)) if k != task.source])
        values = {"source": _name(rng, scene, task.source, held_out), "target": _name(rng, scene, target, held_out)}
        template = language.UNSUPPORTED_FRAMES[frame]
        body, family = template.format(**values), f"unsupported/{frame}"
        source_words = values["source"] if "{source}" in template else None
        if template.startswith("{source}"):
            request = "plain"  # a goal stated is a sentence of its own
    text = language.REQUESTS[request].format(frame=body, Frame=body[0].upper() + body[1:])
    if not text.endswith("?"):
        text += rng.choice(("", ".", "!"))
    source, source_phrase = None, ""
    if source_words is not None:
        found = _phrase_in(text, source_words)
        if found is None:
            return None  # the reader would not find the source's phrase as written: draw another
        source, source_phrase = task.source, found
    family = f"{family}/{request}/unsupported"
    return Impossible("", "unsupported", text, "request", "", source, source_phrase, None, family)


def _plain_body(rng: random.Random, scene: Scene, task: Task, held_out: bool) -> tuple[str, str]:
    """``task`` in one of its kind's frames (no request form), lower case, and its source's name."""
    kind = get_kind(task.kind)
    frames = kind.frames
    pool = language._parts(frames, held_out, language.HELD_OUT | kind.held_out_frames)
    frame = rng.choice([n for n in pool if n not in kind.natural_frames])
    values = {"source": _name(rng, scene, task.source, held_out), "target": ""}
    if task.target is not None:
        values["target"] = _name(rng, scene, task.target, held_out)
    if task.target_cell is not None:
        values["point"] = language.format_point(*task.target_cell, "brackets")
    values |= {role: _name(rng, scene, index, held_out) for role, index in task.roles}
    values["points"] = " and ".join(language.format_point(*p, "brackets") for p in task.points)
    return frames[frame].format(**values), values["source"]


def sample_impossible(
    rng: random.Random,
    profile: SceneProfile,
    reason: str,
    held_out: bool = False,
    attempts: int = 100,
    kinds: tuple[str, ...] | None = None,
) -> tuple[Scene, Impossible]:
    """An ordinary scene and a request about it that cannot be done for ``reason``, worded in the
    sentences of one of ``kinds`` (default: every registered kind; a point off the table or taken
    needs a kind whose target is a point)."""
    if reason not in REFUSAL_REASONS:
        raise ValueError(f"unknown refusal reason {reason!r}; allowed: {', '.join(REFUSAL_REASONS)}")
    pool = [k for k in (kinds or task_kinds()) if reason not in _POINT_REASONS or get_kind(k).target == "point"]
    if not pool:
        raise ConstraintError(f"no kind of {', '.join(kinds or task_kinds())} names a point for an {reason} request")
    for _ in range(attempts):
        kind = rng.choice(pool)
        try:
            scene, task = sample_episode(rng, kind, profile)
        except ConstraintError:
            continue
        if reason == "unsupported":
            made = _unsupported(rng, scene, task, profile, held_out)
        else:
            made = _build(rng, scene, task, reason, held_out)
        if made is not None:
            return scene, made
    raise ConstraintError(f"no {reason} request found in {attempts} scenes under profile {profile.name!r}")


_REFUSAL_LINE = re.compile(r"^(?:Source|Target), (.+): (absent|ambiguous|not-graspable)$", re.MULTILINE)
# Words that join a second request ("next" not as in "next to").
_SEQUENCE_WORDS = re.compile(r"\b(then|after that|afterwards|next(?! to\b)|and also)\b", re.IGNORECASE)


def refusal_message(refusal: Refusal, instruction: str) -> str:
    """The refusal in a sentence for a person: what in the request cannot be done, and for an
    ambiguous one the objects that fit, so that the request can be asked again."""
    found = _REFUSAL_LINE.search(refusal.reasoning)
    phrase = f"'{found[1]}'" if found else "the object named"
    reason = refusal.reason
    if reason == "absent":
        return f"no object on the table fits {phrase}"
    if reason == "ambiguous":
        fits = ", ".join(f"the {o.name} at [{o.x}, {o.y}]" for o in refusal.candidates)
        return f"{phrase} fits {len(refusal.candidates) or 'several'} objects ({fits}); say which one"
    if reason == "not-graspable":
        return f"{phrase} is a container: it cannot be grasped and moved"
    if reason == "off-table":
        point = language.named_point(instruction)
        where = f"[{point[0]}, {point[1]}]" if point else "the point named"
        return f"{where} is off the table (x and y run from 0 to 99)"
    if reason == "unreachable":
        point = language.find_point(instruction)
        where = f"[{point[0]}, {point[1]}]" if point else "the point named"
        return f"another object stands at {where}"
    if _SEQUENCE_WORDS.search(instruction):
        return "the request holds more than one task; a plan does one task at a time, so ask for each in turn"
    kinds = "; ".join(f"{name}: {get_kind(name).summary}" for name in task_kinds())
    return f"no task kind does this (the kinds: {kinds})"
