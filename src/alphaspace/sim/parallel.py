"""Evaluating many episodes over processes. Each episode runs in a fresh simulation that depends only
on its (scene, task, plan), and results come back in input order, so any worker count gives
identical outcomes."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterable, Iterator
from typing import Any

from alphaspace.runtime import configure_process
from alphaspace.sim.outcome import Outcome
from alphaspace.tasks import Task
from alphaspace.world import Plan, Scene

Episode = tuple[Scene, Task, Plan | list[Any]]


def _run(item: tuple[Episode, str]) -> Outcome:
    (scene, task, plan), judge = item
    if judge == "kinematic":
        from alphaspace.sim.kinematic import kinematic_execute

        return kinematic_execute(scene, task, plan)
    from alphaspace.sim.execute import execute

    return execute(scene, task, plan)


def iter_evaluate(episodes: Iterable[Episode], workers: int | None = None, judge: str = "physics") -> Iterator[Outcome]:
    """Outcomes of ``episodes`` in order, computed by ``workers`` processes (default: all cores)."""
    if judge not in ("physics", "kinematic"):
        raise ValueError(f"judge must be 'physics' or 'kinematic', got {judge!r}")
    items = ((episode, judge) for episode in episodes)
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        yield from map(_run, items)
        return
    # Spawned workers start clean (no inherited MuJoCo or GL state), with the process defaults.
    with multiprocessing.get_context("spawn").Pool(workers, initializer=configure_process) as pool:
        yield from pool.imap(_run, items, chunksize=4)


def evaluate(episodes: Iterable[Episode], workers: int | None = None, judge: str = "physics") -> list[Outcome]:
    return list(iter_evaluate(episodes, workers, judge))
