"""Disturbances: what the world does to an episode that no plan asked for, so that a closed loop has
something to recover from. Each is off by default, fires in an episode with a probability (its
rate) and at most once, and is drawn from the episode's seed alone, so an episode is disturbed the
same way on any worker, by either judge, open loop or closed:

* ``slip``: the held object falls out of the closed fingers before the first transport step (the
  first step that starts with the source held off the table, keeps the gripper closed and goes more
  than ``CARRY_UNITS`` across the table from it: the carry of a pick and place, so the object falls
  from the lift's height onto where it was picked up).
  The gripper stays closed; the judge reports the step ``dropped`` ("Dropped the red cube.").
* ``nudge``: the source moves ``NUDGE_DISTANCE`` units (2-4 cm) in a drawn direction before the
  episode's first step: after the plan is made, before the hand gets to the object.
* ``moving-target``: the target object moves ``TARGET_DISTANCE`` units (5-25 cm) at the first
  transport step (the plan was made for where it stood), to a spot clear of where the plan is
  about to let the carried object go (the target's old spot, taken as the source standing there),
  so that the robot can pick it up again. A point has no object to move and a shape sorter is
  fixed to the table, so neither moves.
* ``no-path``: the motion planner finds no path for the first transport step (EB-Manipulation's
  "Could not find a path.", which its planner meets now and then): the step does not run and is
  reported ``unreachable``, so the plan ends with the source still in the closed fingers, and the
  policy plans again from a scene that marks it held (``Scene.held``).
* ``noise``: every scene the policy is shown in the episode (the first one and each observation)
  has its objects' positions jittered by up to ``NOISE_UNITS`` in x and y; the judge's state is not.

A moved object goes only where its scene's profile lets an object stand (``SceneProfile.conflict``
with every other object on the table, ``position_range``), the first of ``PLACE_TRIES`` drawn
offsets that fits; where none fits it stays, and the episode's notes say so. The judges and their
feedback are unchanged: a disturbance acts through each judge's hooks (``slip``, ``move_object``)
and the judge reports what then happens as it reports anything.

``Disturbances`` holds the rates; ``Disturbances.draw(seed)`` what fires in one episode
(``Draws``); ``DisturbedEpisode`` wraps a judge's ``SteppedEpisode`` and applies them;
``execute_disturbed`` runs a whole plan through one (the open loop).
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from alphaspace.errors import AlphaSpaceError, SceneError
from alphaspace.judging.outcome import (
    UNREACHABLE,
    Observation,
    Outcome,
    StepFeedback,
    SteppedEpisode,
    plan_steps,
    read_step,
    step_values,
)
from alphaspace.tasks import Task
from alphaspace.world import CLOSED, GRID_SIZE, SORTER, Plan, Scene, SceneObject, get_profile

SLIP, NUDGE, MOVING_TARGET, NO_PATH, NOISE = "slip", "nudge", "moving-target", "no-path", "noise"
KINDS = (SLIP, NUDGE, MOVING_TARGET, NO_PATH, NOISE)
NO_PATH_MESSAGE = "Could not find a path."
NUDGE_DISTANCE = (4.0, 8.0)  # units (1 unit = 5 mm)
TARGET_DISTANCE = (10.0, 50.0)
NOISE_UNITS = 1
CARRY_UNITS = 2.0  # a transport step goes farther than this across the table from the held object
PLACE_TRIES = 256


class DisturbanceError(AlphaSpaceError, ValueError):
    """A disturbance rate outside [0, 1], or an unknown disturbance."""


@dataclass(frozen=True)
class Disturbances:
    """The rate of each disturbance (0: off) and a ``salt`` that draws another set of episodes
    disturbed (0: the draws a suite's seeds fix)."""

    slip: float = 0.0
    nudge: float = 0.0
    moving_target: float = 0.0
    noise: float = 0.0
    salt: int = 0
    no_path: float = 0.0

    def __post_init__(self) -> None:
        for name, rate in self.rates().items():
            if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0.0 <= rate <= 1.0:
                raise DisturbanceError(f"the {name} rate must be a number in [0, 1], got {rate!r}")

    def rates(self) -> dict[str, float]:
        return {
            SLIP: self.slip,
            NUDGE: self.nudge,
            MOVING_TARGET: self.moving_target,
            NO_PATH: self.no_path,
            NOISE: self.noise,
        }

    @property
    def active(self) -> bool:
        return any(self.rates().values())

    def draw(self, seed: int) -> Draws:
        """What fires in the episode of ``seed``: each disturbance by its own draw, so that raising one
        rate fires it in more episodes and changes no other's."""
        fires = frozenset(name for name, rate in self.rates().items() if _rng(self.salt, seed, name).random() < rate)
        return Draws(seed, self.salt, fires)

    def to_dict(self) -> dict[str, float | int]:
        """The rates that are on (and the salt where it is not 0), as a suite line holds them."""
        data: dict[str, float | int] = {name: rate for name, rate in self.rates().items() if rate}
        if self.salt:
            data["salt"] = self.salt
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Disturbances:
        if not isinstance(data, dict):
            raise DisturbanceError(f"disturbances must be a mapping of rates, got {data!r}")
        unknown = set(data) - {*KINDS, "salt"}
        if unknown:
            raise DisturbanceError(f"unknown disturbances {sorted(unknown)}; known: {', '.join(KINDS)}")
        rates = {name.replace("-", "_"): data[name] for name in KINDS if name in data}
        return cls(**rates, salt=int(data.get("salt", 0)))


@dataclass(frozen=True)
class Draws:
    """What fires in one episode (``Disturbances.draw``); the magnitudes are drawn when they act,
    from the same seed."""

    seed: int
    salt: int = 0
    fires: frozenset[str] = frozenset()

    def rng(self, *key: Any) -> random.Random:
        return _rng(self.salt, self.seed, *key)

    def view(self, observation: Observation, number: int) -> Observation:
        """``observation`` as the policy is shown it the ``number``-th time in the episode (0: the
        first scene): jittered when ``noise`` fires."""
        if NOISE not in self.fires:
            return observation
        rng = self.rng(NOISE, number)
        objects = []
        for obj in observation.scene.objects:
            x, y = (min(max(v + rng.randint(-NOISE_UNITS, NOISE_UNITS), 0), GRID_SIZE - 1) for v in (obj.x, obj.y))
            objects.append(dataclasses.replace(obj, x=x, y=y))
        return dataclasses.replace(observation, scene=dataclasses.replace(observation.scene, objects=tuple(objects)))

    def first_view(self, scene: Scene) -> Scene:
        """The scene the policy plans its first plan from."""
        return self.view(Observation(scene, ()), 0).scene


def _rng(*key: Any) -> random.Random:
    return random.Random("/".join(str(part) for part in key))  # a string seed: the same in every process


class Disturbable(SteppedEpisode, Protocol):
    """A judge's episode with the hooks a disturbance acts through."""

    def slip(self) -> bool: ...

    def move_object(self, index: int, dx: float, dy: float) -> None: ...


class DisturbedEpisode:
    """A judge's episode (``KinematicEpisode``, ``sim.PhysicsEpisode``) with ``draws`` applied; a
    ``SteppedEpisode`` itself. ``observe`` is what the policy is shown (jittered by ``noise``);
    ``events`` says what each disturbance did, and ``outcome`` adds it to its notes."""

    def __init__(self, episode: Disturbable, scene: Scene, task: Task, draws: Draws) -> None:
        self.episode, self.scene, self.task, self.draws = episode, scene, task, draws
        self.pending = set(draws.fires) - {NOISE}
        self.events: list[str] = []
        self.fired: set[str] = set()
        self.views = 0

    @property
    def steps(self) -> list[StepFeedback]:
        return self.episode.steps  # type: ignore[attr-defined, no-any-return]

    def step(self, raw: Any) -> StepFeedback:
        number = len(self.steps) + 1
        if NUDGE in self.pending:
            self.pending.discard(NUDGE)
            self._move(NUDGE, self.task.source, NUDGE_DISTANCE, number)
        if NO_PATH in self.pending and self._transport(raw):  # the others wait for the next carry
            self.pending.discard(NO_PATH)
            self.fired.add(NO_PATH)
            self.events.append(f"{NO_PATH}: no path for step {number}; the {self._name(self.task.source)} stayed held")
            feedback = StepFeedback(number, step_values(raw), UNREACHABLE, NO_PATH_MESSAGE)
            self.steps.append(feedback)
            return feedback
        if self.pending & {SLIP, MOVING_TARGET} and self._transport(raw):
            if SLIP in self.pending:
                self.pending.discard(SLIP)
                if self.episode.slip():
                    self.fired.add(SLIP)
                    self.events.append(f"{SLIP}: the {self._name(self.task.source)} fell before step {number}")
            if MOVING_TARGET in self.pending:
                self.pending.discard(MOVING_TARGET)
                target = self.task.target
                if target is None or self.scene.objects[target].shape == SORTER:
                    self.events.append(f"{MOVING_TARGET}: the task has no target object that can move")
                else:
                    self._move(MOVING_TARGET, target, TARGET_DISTANCE, number)
        return self.episode.step(raw)

    def _transport(self, raw: Any) -> bool:
        """Whether ``raw`` is a transport step: it keeps the gripper closed, starts with the source
        held off the table and carries it across the table (not the lift: a physics grasp may already
        raise the object off the table)."""
        action, _, _ = read_step(raw)
        if action is None or action.gripper != CLOSED:
            return False
        observation = self.episode.observe()
        source = observation.scene.objects[self.task.source]
        away = math.hypot(action.x - source.x, action.y - source.y) > CARRY_UNITS
        return observation.held == self.task.source and away

    def _move(self, name: str, index: int, distance: tuple[float, float], number: int) -> None:
        observation = self.episode.observe()
        scene, also = observation.scene, []
        if name == MOVING_TARGET:  # the carried object is about to be let go where the target stood
            target = scene.objects[index]
            also.append(dataclasses.replace(scene.objects[self.task.source], x=target.x, y=target.y))
        offset = free_offset(scene, index, distance, self.draws.rng(name, "offset"), observation.held, also)
        if offset is None:
            self.events.append(f"{name}: no room to move the {self._name(index)}; it stayed")
            return
        self.episode.move_object(index, *offset)
        self.fired.add(name)
        moved = math.hypot(*offset)
        self.events.append(f"{name}: the {self._name(index)} moved {moved:.1f} units before step {number}")

    def _name(self, index: int) -> str:
        return self.scene.objects[index].name

    def observe(self) -> Observation:
        self.views += 1
        return self.draws.view(self.episode.observe(), self.views)

    def finish(self) -> None:
        self.episode.finish()

    def withdraw(self) -> None:
        """The judge's ``withdraw``, where it has one (the kinematic judge's)."""
        withdraw = getattr(self.episode, "withdraw", None)
        if withdraw is not None:
            withdraw()

    def outcome(self) -> Outcome:
        outcome = self.episode.outcome()
        return dataclasses.replace(outcome, notes=(*outcome.notes, *self.events))


def free_offset(
    scene: Scene,
    index: int,
    distance: tuple[float, float],
    rng: random.Random,
    ignore: int | None = None,
    also: Sequence[SceneObject] = (),
) -> tuple[int, int] | None:
    """A whole-unit offset (dx, dy) of ``distance`` (low, high) units in a drawn direction that moves
    object ``index`` of ``scene`` to where its profile lets it stand (clear of every other object
    but ``ignore``, one held in the air, and of ``also``); the first of ``PLACE_TRIES`` draws that
    fits, else None."""
    try:
        profile = get_profile(scene.profile)
    except SceneError:
        profile = get_profile("default")
    obj = scene.objects[index]
    low, high = profile.position_range(obj.shape)
    others = [o for k, o in enumerate(scene.objects) if k not in (index, ignore)] + list(also)
    for _ in range(PLACE_TRIES):
        angle, length = rng.uniform(0, 2 * math.pi), rng.uniform(*distance)
        dx, dy = round(length * math.cos(angle)), round(length * math.sin(angle))
        x, y = obj.x + dx, obj.y + dy
        if math.hypot(dx, dy) < distance[0] or not (low <= x <= high and low <= y <= high):
            continue
        here = (obj.shape, obj.height, x, y)
        if not any(profile.conflict(here, (o.shape, o.height, o.x, o.y)) for o in others):
            return dx, dy
    return None


def execute_disturbed(episode: Disturbable, scene: Scene, task: Task, plan: Plan | list[Any], draws: Draws) -> Outcome:
    """Run ``plan`` whole (open loop) on ``episode`` with ``draws`` applied, then judge it."""
    disturbed = DisturbedEpisode(episode, scene, task, draws)
    for raw in plan_steps(plan):
        disturbed.step(raw)
    disturbed.finish()
    return disturbed.outcome()
