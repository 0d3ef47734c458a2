"""Judging a plan without a simulator: the steps' outcome and feedback (``Outcome``,
``StepFeedback``, shared with the physics judge in ``alphaspace.sim``) and the kinematic checker
(``kinematic_execute``: geometry rules only). The success conditions both judges read are the task
kinds' (``alphaspace.tasks.conditions``). Nothing here imports MuJoCo."""

from __future__ import annotations

from alphaspace.judging.kinematic import kinematic_execute
from alphaspace.judging.outcome import Outcome, StepFeedback

__all__ = ["Outcome", "StepFeedback", "kinematic_execute"]
