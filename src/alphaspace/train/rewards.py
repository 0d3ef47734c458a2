"""Rewards for reinforcement learning, from our judges: any answer to an episode is scored by running
its plan.

Terms (each 0 or 1; ``DEFAULT_WEIGHTS`` gives their weights in the total):

* ``success``: the task kind's success check, by the kinematic checker, or in physics for a sampled
  share of the answers (``physics_fraction``; how often the two judges agree is counted);
* ``valid``: the answer parses into in-range steps, as many as the task kind's plans have;
* ``grasped``: the gripper closed on the object the task names;
* ``lifted``: after the grasp, the next step carried it clear of every other object (its bottom above
  their tops) without a collision;
* ``placed``: it came to rest within ``NEAR`` grid units of where the task wants it (the kind's
  destination), out of the gripper.

The shaped terms are read from the kinematic checker's steps and final poses, so every answer gets
them in about 10 ms. ``RewardPool`` scores a batch over worker processes; an answer whose worker
crashes or runs past ``timeout`` scores 0 on every term, is counted, and the batch goes on.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from alphaspace.dataset import splitmix64
from alphaspace.runtime import configure_process

TERMS = ("success", "valid", "grasped", "lifted", "placed")
DEFAULT_WEIGHTS = {"success": 1.0, "valid": 0.1, "grasped": 0.1, "lifted": 0.1, "placed": 0.1}
NEAR = 3.0  # grid units (15 mm): a resting place this close to the destination counts as placed
ZERO = dict.fromkeys(TERMS, 0.0)


@dataclass(frozen=True)
class Scored:
    terms: dict[str, float]
    judge: str  # kinematic | physics | failed
    agrees: bool | None = None  # physics only: whether the kinematic checker said the same
    error: str = ""


def score_answer(scene_json: str, task_json: str, answer: str, physics: bool = False) -> Scored:
    """The reward terms of ``answer`` for the episode (a scene and a task as JSON, as dataset rows and
    suites store them)."""
    import json

    from alphaspace import tokens
    from alphaspace.errors import ParseError
    from alphaspace.judging.kinematic import kinematic_execute
    from alphaspace.tasks import Task
    from alphaspace.tasks.kinds import get_kind
    from alphaspace.world import CLOSED, Scene

    scene = Scene.from_json(scene_json)
    task = Task.from_dict(json.loads(task_json))
    try:  # every prompt here can be done: a refusal of it earns nothing
        plan = tokens.parse_answer(answer, steps=get_kind(task.kind).steps)
    except ParseError as error:
        return Scored(dict(ZERO), "kinematic", error=str(error))
    outcome = kinematic_execute(scene, task, plan)
    source = scene.objects[task.source]
    terms = dict(ZERO, valid=1.0, success=float(outcome.success))
    steps = list(outcome.steps)
    closed = next((k for k, a in enumerate(plan.actions) if a.gripper == CLOSED), None)
    if closed is not None and f"Grasped the {source.name}." in steps[closed].message:
        terms["grasped"] = 1.0
        lift = closed + 1
        if lift < len(plan.actions) and steps[lift].status == "reached":
            others = [o.height for i, o in enumerate(scene.objects) if i != task.source]
            carried_bottom = plan.actions[lift].z - plan.actions[closed].z
            terms["lifted"] = float(carried_bottom >= max(others, default=0))
    pose = outcome.final_poses[task.source]
    x, y = get_kind(task.kind).destination(scene, task)
    held = "robot" in pose.touching
    terms["placed"] = float(not held and math.hypot(pose.position[0] - x, pose.position[1] - y) <= NEAR)
    if not physics:
        return Scored(terms, "kinematic")
    from alphaspace.sim.execute import execute

    judged = execute(scene, task, plan)
    agrees = judged.success == outcome.success
    return Scored(terms | {"success": float(judged.success)}, "physics", agrees)


Scorer = Callable[[str, str, str, bool], Scored]


def _start_worker(scorer: Scorer) -> None:
    """A scoring worker's start: the process defaults, and the scorer's modules imported (the scorer
    itself arrived unpickled, its module with it)."""
    configure_process()
    import alphaspace.judging.kinematic
    import alphaspace.tokens  # noqa: F401


def _started(_: int) -> int:
    """A no-op each worker answers once it has started (``RewardPool._over_processes``)."""
    import time

    time.sleep(0.05)  # so that the pool hands one to each worker
    return 0


def _score(item: tuple[Scorer, str, str, str, bool]) -> Scored:
    scorer, scene_json, task_json, answer, physics = item
    return scorer(scene_json, task_json, answer, physics)


@dataclass
class PoolStats:
    scored: int = 0
    physics: int = 0
    agreed: int = 0
    failed: int = 0
    seconds: float = 0.0  # wall time spent scoring (this process waiting on the pool included)
    errors: list[str] = field(default_factory=list)  # the latest few failures, for the log


class RewardPool:
    """Scores answers over ``workers`` processes (0: in this process). Every ``physics_fraction``-th
    answer, chosen by a hash of ``seed`` and the answer's running number (so a rerun judges the same
    ones), is judged in physics too."""

    def __init__(
        self,
        workers: int = 2,
        timeout: float = 60.0,
        physics_fraction: float = 0.0,
        seed: int = 0,
        scorer: Scorer = score_answer,
    ) -> None:
        if not 0.0 <= physics_fraction <= 1.0:
            raise ValueError(f"physics_fraction must be in [0, 1], got {physics_fraction}")
        self.workers = workers
        self.timeout = timeout
        self.physics_fraction = physics_fraction
        self.seed = seed
        self.scorer = scorer
        self.stats = PoolStats()
        self._pool: Any = None

    def _physics(self, number: int) -> bool:
        return splitmix64(self.seed * 1_000_003 + number) / 2**64 < self.physics_fraction

    def score(self, items: Sequence[tuple[str, str, str]]) -> list[Scored]:
        """``(scene_json, task_json, answer)`` items scored in order; a failure scores zeros."""
        import time

        started = time.monotonic()
        first = self.stats.scored
        jobs = [(self.scorer, *item, self._physics(first + k)) for k, item in enumerate(items)]
        self.stats.scored += len(jobs)
        results = [self._guarded(job) for job in jobs] if self.workers == 0 else self._over_processes(jobs)
        for result in results:
            if result.judge == "failed":
                self.stats.failed += 1
                self.stats.errors = [*self.stats.errors[-9:], result.error]
            elif result.judge == "physics":
                self.stats.physics += 1
                self.stats.agreed += bool(result.agrees)
        self.stats.seconds += time.monotonic() - started
        return results

    @staticmethod
    def _guarded(job: tuple[Any, ...]) -> Scored:
        try:
            return _score(job)
        except Exception as error:  # a bad answer or episode fails that answer, not the batch
            return Scored(dict(ZERO), "failed", error=f"{type(error).__name__}: {error}")

    def _over_processes(self, jobs: list[tuple[Any, ...]]) -> list[Scored]:
        import time

        if self._pool is None:
            # Each worker starts, and imports what the scorer needs, before any answer's clock runs: a
            # slow start on a busy machine must not fail the first batch's answers.
            self._pool = multiprocessing.get_context("spawn").Pool(
                self.workers, initializer=_start_worker, initargs=(self.scorer,)
            )
            self._pool.map(_started, range(self.workers), chunksize=1)
        pending = [self._pool.apply_async(_score, (job,)) for job in jobs]
        deadline = time.monotonic() + self.timeout
        results: list[Scored] = []
        stuck = False
        for handle in pending:
            try:
                results.append(handle.get(max(0.0, deadline - time.monotonic())))
            except multiprocessing.TimeoutError:  # a crashed worker never answers: the same
                stuck = True
                results.append(Scored(dict(ZERO), "failed", error=f"no answer in {self.timeout:g} s (crash or hang)"))
            except Exception as error:
                results.append(Scored(dict(ZERO), "failed", error=f"{type(error).__name__}: {error}"))
        if stuck:  # workers may hang on: start afresh
            self._pool.terminate()
            self._pool = None
        return results

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool = None


class RewardFunctions:
    """TRL reward functions, one per term (``reward_<term>``), all from one scoring of each batch:
    TRL calls each with the batch's completions and the dataset's ``scene`` and ``task`` columns.
    ``prefill`` is what the chat template's generation prompt wrote of each answer (``<think>``), read
    back in front of every completion."""

    def __init__(self, pool: RewardPool, terms: Sequence[str] = TERMS, prefill: str = "") -> None:
        unknown = [t for t in terms if t not in TERMS]
        if unknown:
            raise ValueError(f"unknown reward {', '.join(unknown)}; known: {', '.join(TERMS)}")
        self.pool = pool
        self.terms = list(terms)
        self.prefill = prefill
        self._last: tuple[Any, list[Scored]] | None = None

    def scores(self, completions: Sequence[Any], scene: Sequence[str], task: Sequence[str]) -> list[Scored]:
        answers = [self.prefill + _text(c) for c in completions]
        key = (tuple(answers), tuple(scene), tuple(task))
        if self._last is None or self._last[0] != key:
            self._last = (key, self.pool.score(list(zip(scene, task, answers, strict=True))))
        return self._last[1]

    def functions(self) -> list[Callable[..., list[float]]]:
        def make(term: str) -> Callable[..., list[float]]:
            def reward(completions: Sequence[Any], scene: Sequence[str], task: Sequence[str], **_: Any) -> list[float]:
                return [s.terms[term] for s in self.scores(completions, scene, task)]

            reward.__name__ = f"reward_{term}"
            return reward

        return [make(term) for term in self.terms]


def _text(completion: Any) -> str:
    """A completion as TRL passes it: text, or a conversation's last message."""
    if isinstance(completion, str):
        return completion
    if isinstance(completion, list) and completion and isinstance(completion[-1], dict):
        return str(completion[-1].get("content", ""))
    return str(completion)
