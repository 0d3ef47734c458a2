"""Judging a plan without a simulator: the steps' outcome and feedback (``Outcome``,
``StepFeedback``, shared with the physics judge in ``alphaspace.sim``), the scene a judge reads back
(``Observation``) and the interface of an episode run a step at a time (``SteppedEpisode``), and the
kinematic checker (``kinematic_execute``: geometry rules only; ``KinematicEpisode`` a step at a
time). The success conditions both judges read are the task kinds' (``alphaspace.tasks.conditions``).
Nothing here imports MuJoCo."""

from __future__ import annotations

from alphaspace.judging.kinematic import KinematicEpisode, KinematicWorld, kinematic_execute
from alphaspace.judging.outcome import Observation, Outcome, StepFeedback, SteppedEpisode

__all__ = [
    "KinematicEpisode",
    "KinematicWorld",
    "Observation",
    "Outcome",
    "StepFeedback",
    "SteppedEpisode",
    "kinematic_execute",
]
