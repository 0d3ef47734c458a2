"""The physics judge: a MuJoCo Franka Panda that carries out plans on the table and says whether
they worked.

* ``execute(scene, task, plan) -> Outcome``: physics (``alphaspace.sim.execute``).
* ``PhysicsEpisode(scene, task)``: the same a step at a time (``step``, ``observe``, ``finish``,
  ``outcome``; ``judging.outcome.SteppedEpisode``), so that an episode can stop, be observed and go on.
* ``alphaspace.judging.kinematic_execute(scene, task, plan) -> Outcome``, the same interface with
  geometry rules only, for quick filtering, lives outside this package: it needs no simulator.
* ``evaluate(episodes, workers)``: many episodes over processes, identical for any worker count.
* ``render_scene`` / ``render_episode``: headless pictures and animations (``alphaspace.sim.render``).
* ``gymnasium.make("alphaspace/Manipulation-v0")`` once this package is imported.

See ``docs/sim.md`` for the frames, the action mapping and the shapes; the success conditions both
judges read are the task kinds' (``alphaspace.tasks.conditions``).
"""

from __future__ import annotations

from alphaspace.judging.outcome import Observation, Outcome, StepFeedback
from alphaspace.sim.execute import PhysicsEpisode, Simulation, execute
from alphaspace.sim.parallel import evaluate
from alphaspace.sim.robot import SimulationError
from alphaspace.tasks.conditions import ObjectPose
from alphaspace.tasks.kinds import judge

ENV_ID = "alphaspace/Manipulation-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="alphaspace.sim.env:ManipulationEnv")


_register()

__all__ = [
    "ENV_ID",
    "ObjectPose",
    "Observation",
    "Outcome",
    "PhysicsEpisode",
    "Simulation",
    "SimulationError",
    "StepFeedback",
    "evaluate",
    "execute",
    "judge",
]
