"""The physics judge: a MuJoCo Franka Panda that carries out plans on the table and says whether
they worked.

* ``execute(scene, task, plan) -> Outcome``: physics (``alphaspace.sim.execute``).
* ``kinematic_execute(scene, task, plan) -> Outcome``: geometry rules only, for quick filtering.
* ``evaluate(episodes, workers)``: many episodes over processes, identical for any worker count.
* ``render_scene`` / ``render_episode``: headless pictures and animations (``alphaspace.sim.render``).
* ``gymnasium.make("alphaspace/Manipulation-v0")`` once this package is imported.

See ``docs/sim.md`` for the frames, the action mapping, the shapes and the success checks.
"""

from __future__ import annotations

from alphaspace.sim.checks import CHECKS, ObjectPose, judge
from alphaspace.sim.execute import Simulation, execute
from alphaspace.sim.kinematic import kinematic_execute
from alphaspace.sim.outcome import Outcome, StepFeedback
from alphaspace.sim.parallel import evaluate
from alphaspace.sim.robot import SimulationError

ENV_ID = "alphaspace/Manipulation-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="alphaspace.sim.env:ManipulationEnv")


_register()

__all__ = [
    "CHECKS",
    "ENV_ID",
    "ObjectPose",
    "Outcome",
    "Simulation",
    "SimulationError",
    "StepFeedback",
    "evaluate",
    "execute",
    "judge",
    "kinematic_execute",
]
